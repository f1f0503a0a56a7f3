"""The wire contract: key expressions (:mod:`.keys`) and msgpack payloads (:mod:`.control` for
the robots' traffic, :mod:`.admin` for operations) that every process shares, checked by
the field rules of :mod:`.fields` (``docs/protocol.md``). Used as a namespace:
``wire.key_tx(...)``, ``wire.decode_state(...)``.
"""

from synform.wire.admin import *  # noqa: F403
from synform.wire.control import *  # noqa: F403
from synform.wire.fields import *  # noqa: F403
from synform.wire.keys import *  # noqa: F403
