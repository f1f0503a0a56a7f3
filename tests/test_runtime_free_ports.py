"""Free ports: the kernel's choice, or random free ones within ``$SYNFORM_PORT_RANGE``."""

from __future__ import annotations

import socket

import pytest

from synform.runtime.transport import PORT_RANGE_ENV, TransportError, free_ports


def test_a_port_comes_from_the_range_and_a_bound_one_is_skipped(monkeypatch) -> None:
    with socket.socket() as probe:  # a port that was free a moment ago
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    monkeypatch.setenv(PORT_RANGE_ENV, f"{port}-{port}")
    assert free_ports(1) == [port]
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", port))
        with pytest.raises(TransportError, match="fewer than 1 free ports"):
            free_ports(1)


@pytest.mark.parametrize(("value", "message"), [("x", "is not LO-HI"), ("9-0", "not a range")])
def test_a_bad_range_is_named(monkeypatch, value: str, message: str) -> None:
    monkeypatch.setenv(PORT_RANGE_ENV, value)
    with pytest.raises(TransportError, match=f"{PORT_RANGE_ENV}: .*{message}"):
        free_ports(1)


def test_without_the_range_the_kernel_chooses(monkeypatch) -> None:
    monkeypatch.delenv(PORT_RANGE_ENV, raising=False)
    assert len(set(free_ports(4))) == 4


@pytest.mark.parametrize("ranged", [True, False])
def test_a_port_to_avoid_is_never_chosen(monkeypatch, ranged: bool) -> None:
    """A port chosen for a router that has not bound it yet is free too: ``avoid`` keeps a
    second choice (another shard's) off it."""
    with socket.socket() as a, socket.socket() as b:  # two ports that were free a moment ago
        a.bind(("127.0.0.1", 0))
        b.bind(("127.0.0.1", 0))
        first, second = sorted((a.getsockname()[1], b.getsockname()[1]))
    if ranged:
        monkeypatch.setenv(PORT_RANGE_ENV, f"{first}-{first}")
        with pytest.raises(TransportError, match="fewer than 1 free ports"):
            free_ports(1, avoid={first})
        monkeypatch.setenv(PORT_RANGE_ENV, f"{first}-{second}")
        chosen = {free_ports(1, avoid={first})[0] for _ in range(50)}
        assert first not in chosen and all(first < p <= second for p in chosen)
    else:
        monkeypatch.delenv(PORT_RANGE_ENV, raising=False)
        chosen = free_ports(50)
        assert not set(free_ports(50, avoid=set(chosen))) & set(chosen)
