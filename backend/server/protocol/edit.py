"""Edit a protocol file in place without losing its comments or layout.

``interject calibrate`` writes the parameters it finds back into the researcher's YAML. Re-dumping the
parsed data would drop every comment and reorder keys, so the new value replaces exactly the characters of
the old scalar, located through the YAML node's marks, and the result is validated again.
"""

from __future__ import annotations

import yaml

from backend.server.protocol.loader import parse_protocol


class ProtocolEditError(ValueError):
    """The value to replace is not where the protocol says it is."""


def _mapping_value(node: yaml.Node, key: str) -> yaml.Node:
    if not isinstance(node, yaml.MappingNode):
        raise ProtocolEditError(f"expected a mapping holding {key!r}")
    for key_node, value_node in node.value:
        if isinstance(key_node, yaml.ScalarNode) and key_node.value == key:
            return value_node
    raise ProtocolEditError(f"no key {key!r}")


def set_condition_parameter(text: str, condition_index: int, key: str, value: float) -> str:
    """The protocol text with ``conditions[condition_index].<key>`` set to ``value``; validated."""
    root = yaml.compose(text)
    if root is None:
        raise ProtocolEditError("the protocol is empty")
    conditions = _mapping_value(root, "conditions")
    if not isinstance(conditions, yaml.SequenceNode) or not 0 <= condition_index < len(conditions.value):
        raise ProtocolEditError(f"no condition number {condition_index}")
    scalar = _mapping_value(conditions.value[condition_index], key)
    if not isinstance(scalar, yaml.ScalarNode):
        raise ProtocolEditError(f"conditions[{condition_index}].{key} is not a scalar")
    edited = text[: scalar.start_mark.index] + f"{value:.6g}" + text[scalar.end_mark.index :]
    parse_protocol(edited)
    return edited
