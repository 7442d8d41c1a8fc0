"""ROS1 ⇄ ROS 2 conversion of connections and messages, through rosbags' public typesys and serde API.

``Converter(encoding, family)`` decides once per input connection (``plan``) what the output holds instead: a
``Conversion`` with the converted connection and the function that re-serialises each of its messages.
"""

from scanbatch.convert.connections import (
    PROFILES,
    Conversion,
    Converter,
    Unconvertible,
    UnconvertibleError,
)
from scanbatch.convert.messages import MessageConversionError

__all__ = [
    "PROFILES",
    "Conversion",
    "Converter",
    "MessageConversionError",
    "Unconvertible",
    "UnconvertibleError",
]
