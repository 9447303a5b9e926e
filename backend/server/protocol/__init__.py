"""Study protocols: the schema (:mod:`.schema`) and the YAML loader that locates problems (:mod:`.loader`)."""

from backend.server.protocol.loader import (
    LoadedProtocol,
    Problem,
    ProtocolError,
    load_protocol,
    parse_protocol,
    protocol_json_schema,
    protocol_json_schema_text,
    protocol_sha256,
)
from backend.server.protocol.schema import (
    ATTENTION_CHECK_ITEM_ID,
    AttentionCheck,
    ChoiceItem,
    Condition,
    LikertItem,
    NumberItem,
    Protocol,
    Screening,
    Survey,
    SurveyItem,
    TextItem,
)

__all__ = [
    "ATTENTION_CHECK_ITEM_ID",
    "AttentionCheck",
    "ChoiceItem",
    "Condition",
    "LikertItem",
    "LoadedProtocol",
    "NumberItem",
    "Problem",
    "Protocol",
    "ProtocolError",
    "Screening",
    "Survey",
    "SurveyItem",
    "TextItem",
    "load_protocol",
    "parse_protocol",
    "protocol_json_schema",
    "protocol_json_schema_text",
    "protocol_sha256",
]
