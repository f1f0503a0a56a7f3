"""Loss, partitions, duplication, corruption, bound violations and the rate limit, on the
pure link models: each does exactly what the scenario says, at the configured rate."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from link_helpers import delays_s, link, links, send

from synform.network_emulator.link_models import link_rng
from synform.network_emulator.loss_models import GilbertElliottLoss

UNIFORM = {"dist": "uniform", "min_s": 0.0, "max_s": 1.0}
NET = {"dmax_s": 1.0, "delay": UNIFORM}


def within(observed: float, expected: float, n: int, sigmas: float = 4.0) -> bool:
    """``observed`` is a rate over ``n`` Bernoulli trials of probability ``expected``."""
    return abs(observed - expected) <= sigmas * np.sqrt(expected * (1 - expected) / n)


def lost_flags(traffic: list) -> np.ndarray:
    return np.array([not copies for _, copies in traffic])


def bursts(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive losses."""
    return np.array([len(list(g)) for k, g in itertools.groupby(lost) if k])


def test_bernoulli_loss_rate():
    n = 20_000
    lost = lost_flags(send(link({**NET, "loss": {"model": "bernoulli", "p": 0.2}}), n))
    assert within(lost.mean(), 0.2, n)
    assert bursts(lost).mean() == pytest.approx(1 / 0.8, rel=0.05)  # independent: geometric


def test_gilbert_loss_rate_and_mean_burst_length():
    """netem ``gemodel 5% 25%``: loss rate p/(p+r) = 1/6, mean burst 1/r = 4 messages."""
    n = 100_000
    ge = {"model": "gilbert_elliott", "p": 0.05, "r": 0.25}
    lk = link({**NET, "loss": ge})
    lost = lost_flags(send(lk, n))
    assert lost.mean() == pytest.approx(0.05 / 0.30, abs=0.01)
    assert bursts(lost).mean() == pytest.approx(4.0, abs=0.25)
    assert lk.stats.dropped_loss == lost.sum()


def test_gilbert_elliott_lossy_states():
    """1-h = 0.7 in the bad state, 1-k = 0.02 in the good one."""
    n = 100_000
    ge = {"model": "gilbert_elliott", "p": 0.1, "r": 0.3, "loss_bad": 0.7, "loss_good": 0.02}
    lost = lost_flags(send(link({**NET, "loss": ge}), n))
    expected = GilbertElliottLoss(0.1, 0.3, 0.7, 0.02).loss_rate
    assert expected == pytest.approx(0.25 * 0.7 + 0.75 * 0.02)
    assert lost.mean() == pytest.approx(expected, abs=0.01)


def test_gemodel_with_p_only_is_bernoulli():
    """netem's defaults (r = 1 - p, 1-h = 1, 1-k = 0) make gemodel p independent loss."""
    n = 50_000
    lost = lost_flags(send(link({**NET, "loss": {"model": "gilbert_elliott", "p": 0.3}}), n))
    assert within(lost.mean(), 0.3, n, sigmas=5)
    assert bursts(lost).mean() == pytest.approx(1 / 0.7, rel=0.05)


def test_partition_drops_exactly_its_window():
    fault = {"match": "leader->f1", "at_s": 2.0, "for_s": 1.5, "partition": True}
    lks = links({**NET, "faults": [fault]})
    plain = links(NET)["leader->f1"]
    sent = [k / 100 for k in range(500)]
    out = [(t, lks["leader->f1"].transmit(t, b"m"), plain.transmit(t, b"m")) for t in sent]
    dropped = {t for t, got, _ in out if not got}
    assert dropped == {t for t in sent if 2.0 <= t < 3.5}
    # Outside the window the link behaves as if there had been no partition.
    assert all(got == ref for t, got, ref in out if t not in dropped)
    assert all(lks["leader->f2"].transmit(t, b"m") for t in sent)  # another link: untouched
    assert lks["leader->f1"].stats.dropped_partition == 150


def test_fault_window_without_end_and_overlapping_windows():
    faults = [
        {"match": "*", "at_s": 1.0, "loss": {"model": "bernoulli", "p": 1.0}},
        {
            "match": "leader->f1",
            "at_s": 2.0,
            "for_s": 1.0,
            "loss": {"model": "bernoulli", "p": 0.0},
        },
    ]
    lk = link({**NET, "faults": faults})
    got = {round(t, 2): bool(c) for t, c in send(lk, 50)}
    assert all(got[t] for t in got if t < 1.0)
    assert not any(got[t] for t in got if 1.0 <= t < 2.0 or t >= 3.0)
    assert all(got[t] for t in got if 2.0 <= t < 3.0)  # the later entry wins while it lasts


def test_payloads_byte_identical_unless_corrupted():
    rng = np.random.default_rng(1)
    payloads = [rng.bytes(int(rng.integers(1, 300))) for _ in range(4000)]
    clean = link({**NET, "duplicate": 0.2})
    for k, p in enumerate(payloads):
        assert all(data == p for _, data in clean.transmit(k * 0.1, p))
    lk = link({**NET, "corrupt": 0.1})
    flipped = 0
    for k, p in enumerate(payloads):
        ((_, data),) = lk.transmit(k * 0.1, p)
        if data != p:
            flipped += 1
            assert len(data) == len(p)
            diff = np.frombuffer(data, np.uint8) ^ np.frombuffer(p, np.uint8)
            assert sum(bin(b).count("1") for b in diff) == 1  # exactly one bit
    assert flipped == lk.stats.corrupted
    assert within(flipped / len(payloads), 0.1, len(payloads))


def test_duplication_rate():
    n = 20_000
    lk = link({**NET, "duplicate": 0.15})
    traffic = send(lk, n)
    copies = np.array([len(c) for _, c in traffic])
    assert set(copies) == {1, 2}
    assert within((copies == 2).mean(), 0.15, n)
    assert lk.stats.duplicated == (copies == 2).sum() and lk.stats.delivered == copies.sum()


def test_bound_violations_arrive_extra_after_dmax():
    n = 20_000
    lk = link({**NET, "violation": {"p": 0.05, "extra": {"dist": "constant", "delay_s": 0.4}}})
    d = np.array(delays_s(send(lk, n)))
    beyond = d > 1.0 + 1e-9
    assert np.allclose(d[beyond], 1.4)
    assert within(beyond.mean(), 0.05, n)
    assert lk.stats.beyond_dmax == beyond.sum()


@pytest.mark.parametrize("queue", [0, 4])
def test_rate_limit_holds(queue):
    rate_hz, burst = 5.0, 3
    net = {
        "delay": {"dist": "constant", "delay_s": 0.0},
        "dmax_s": 1.0,
        "rate": {"msgs_per_s": rate_hz, "burst": burst, "queue": queue},
    }
    lk = link(net)
    traffic = send(lk, 400, interval_s=0.05)  # 20 msg/s offered for 20 s
    out = np.array([c[0][0] for _, c in traffic if c])
    # Token bucket: at most burst + rate·(t_j - t_i) messages leave in any interval.
    for i in range(len(out)):
        j = np.arange(i, len(out))
        assert np.all(j - i + 1 <= burst + rate_hz * (out[j] - out[i]) + 1e-9)
    assert len(out) == pytest.approx(burst + rate_hz * 20, abs=queue + 1)
    st = lk.stats
    assert st.dropped_rate == 400 - len(out) and st.sent == 400
    waits = np.array(delays_s(traffic))
    if queue:
        assert st.queued > 0 and waits.max() <= queue / rate_hz + 1e-9
    else:
        assert st.queued == 0 and waits.max() == 0.0


def test_traffic_at_exactly_the_rate_passes_and_half_rate_drops_every_other():
    net = {"delay": {"dist": "constant", "delay_s": 0.0}, "dmax_s": 1.0}
    exact = link({**net, "rate": {"msgs_per_s": 10.0}})
    assert all(c for _, c in send(exact, 1000))  # k·0.1 s in floats: no rounding drops
    half = link({**net, "rate": {"msgs_per_s": 5.0}})
    assert [bool(c) for _, c in send(half, 1000)] == [k % 2 == 0 for k in range(1000)]


def test_counters_add_up():
    net = {
        **NET,
        "loss": {"model": "gilbert_elliott", "p": 0.05, "r": 0.3},
        "duplicate": 0.1,
        "corrupt": 0.05,
        "rate": {"msgs_per_s": 8.0, "burst": 2},
        "faults": [{"match": "*", "at_s": 10.0, "for_s": 5.0, "partition": True}],
    }
    lk = link(net)
    traffic = send(lk, 1000)
    st = lk.stats.as_dict()
    assert st["sent"] == 1000
    assert st["delivered"] == sum(len(c) for _, c in traffic)
    assert st["sent"] == st["delivered"] - st["duplicated"] + st["dropped"]
    assert st["dropped"] == st["dropped_partition"] + st["dropped_rate"] + st["dropped_loss"]
    assert min(st[k] for k in ("dropped_partition", "dropped_rate", "dropped_loss")) > 0
    assert (
        sum(n for _, n in st["delay_hist"]["bins"]) + st["delay_hist"]["overflow"]
        == (st["delivered"])
    )


def test_seeded_replay_and_links_are_independent():
    a = send(link(NET, seed=5), 300)
    assert send(link(NET, seed=5), 300) == a  # same seed: the same deliveries
    assert send(link(NET, seed=6), 300) != a
    # Heavy traffic and faults on leader->f2 do not move leader->f1's draws.
    lks = links(
        {**NET, "links": [{"match": "leader->f2", "loss": {"model": "bernoulli", "p": 0.5}}]},
        seed=5,
    )
    mixed = []
    for k in range(300):
        for _ in range(3):
            lks["leader->f2"].transmit(k * 0.1, b"x")
        mixed.append((k * 0.1, lks["leader->f1"].transmit(k * 0.1, b"state")))
    assert mixed == a


def test_delay_stream_is_the_one_links_always_used():
    """Stream 0 is ``default_rng([seed, crc32(link)])``: scenarios keep their numbers."""
    import zlib

    old = np.random.default_rng([5, zlib.crc32(b"leader->f1")])
    assert link_rng(5, "leader", "f1").random() == old.random()
