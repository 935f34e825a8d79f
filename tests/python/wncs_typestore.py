"""rosbags' type store with wncs_msgs registered, for the tests that decode our CDR themselves."""

from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MSGS = Path(__file__).resolve().parents[2] / "msgs" / "msg"


def typestore():
    """The standard ROS 2 types plus wncs_msgs from its .msg files (the source of truth)."""
    store = get_typestore(Stores.LATEST)
    types = {}
    for f in sorted(MSGS.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"wncs_msgs/msg/{f.stem}"))
    store.register(types)
    return store
