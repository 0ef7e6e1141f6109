"""Response classes for the media types the API answers besides JSON, so that each route
declares its own type in the OpenAPI document."""
from fastapi.responses import Response, StreamingResponse


class PNGResponse(Response):
    media_type = "image/png"


class EXRResponse(Response):
    media_type = "image/x-exr"


class CSVResponse(Response):
    media_type = "text/csv"


class EventStreamResponse(StreamingResponse):
    media_type = "text/event-stream"


class JSONBytes(Response):
    """JSON already serialised by pydantic (model_dump_json): no second validation pass."""
    media_type = "application/json"


class SchemaJSONResponse(Response):
    media_type = "application/schema+json"
