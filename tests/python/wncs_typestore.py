"""rosbags' type store with wncs_msgs registered, for the tests that decode our CDR themselves."""

from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MSGS = Path(__file__).resolve().parents[2] / "msgs"


def typestore():
    """The standard ROS 2 types plus wncs_msgs from its .msg and .srv files (the source of truth;
    a service as the messages `wncs_msgs/msg/<Name>_Request` and `_Response`: rosbags knows no
    services, and their CDR is that of those messages)."""
    store = get_typestore(Stores.LATEST)
    types = {}
    for f in sorted((MSGS / "msg").glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"wncs_msgs/msg/{f.stem}"))
    store.register(types)
    types = {}
    for f in sorted((MSGS / "srv").glob("*.srv")):
        request, response = f.read_text().split("\n---\n")
        types.update(get_types_from_msg(request, f"wncs_msgs/msg/{f.stem}_Request"))
        types.update(get_types_from_msg(response, f"wncs_msgs/msg/{f.stem}_Response"))
    store.register(types)
    return store
