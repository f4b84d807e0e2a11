"""Refusals and their messages: `CommandError` (HTTP status + a message naming the field and the
allowed range) and the text of a pydantic validation error in the API's one error format,
    {"detail": "<field>: <message> (allowed range [lo, hi] unit)"}.

No web framework here: the session workers raise CommandError too (server/app.py turns it into
the JSON answer).
"""
from __future__ import annotations

from typing import Annotated, get_args, get_origin

import annotated_types
from pydantic import BaseModel, Field, ValidationError

from sim.config import format_validation_error


class ErrorDetail(BaseModel):
    """The body of every error answer (documented in the OpenAPI schema for 4XX/5XX)."""
    detail: str = Field(description="<field>: <message> (allowed range [lo, hi] unit)",
                        examples=["north: Input should be less than or equal to 1000 (allowed range [-1000, 1000] m)"])


WHY = {
    400: "malformed JSON, or an unknown command type",
    401: "the control token (X-Control-Token) is missing",
    403: "the token does not match, or a cross-site write (Origin)",
    404: "no such session, preset, job or scenario",
    409: "refused in the present state (e.g. a mode without its sensors, a step while running, a limit)",
    413: "the request body (or a preset) is too large",
    415: "the request body is not application/json",
    421: "the Host header is not a name this server answers to (DNS rebinding)",
    422: "a field is missing, of the wrong type or out of its range",
    429: "a limit is reached (sessions, clients, commands per second)",
    503: "a session worker is down or being replaced, or the DP system is not available",
    504: "a session worker did not answer in time",
}


def responses(*codes: int) -> dict:
    """OpenAPI `responses` for these error statuses, all with the one error body."""
    return {code: {"model": ErrorDetail, "description": WHY[code]} for code in codes}


ERROR_RESPONSES: dict = responses(421, 422)


class CommandError(Exception):
    """A refused request: HTTP status + a message naming the field and the allowed range."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message

    def __reduce__(self):            # raised in another process (the replay process) and pickled back
        return (CommandError, (self.status, self.message))


def validation_detail(err: ValidationError, model: type[BaseModel]) -> str:
    """"<field>: <message> (allowed range ...)" per error, joined by "; "."""
    parts = []
    for e in err.errors():
        one = ValidationError.from_exception_data(err.title, [_line_error(e)])
        text = format_validation_error(one, model).replace("Value error, ", "").removeprefix("(root): ")
        parts.append(text + _item_range(model, e["loc"]))
    return "; ".join(parts)


def _line_error(e: dict) -> dict:
    out = {"type": e["type"], "loc": e["loc"], "input": e.get("input")}
    if e.get("ctx"):
        out["ctx"] = e["ctx"]
    return out


def _item_range(model: type[BaseModel], loc: tuple) -> str:
    """The range of an item of a list field (loc = (field, index)), which format_validation_error
    does not look into: from the item type's Annotated ge/le, unit from the list field."""
    if len(loc) != 2 or not isinstance(loc[1], int) or loc[0] not in model.model_fields:
        return ""
    info = model.model_fields[loc[0]]
    args = get_args(info.annotation) if get_origin(info.annotation) in (list, tuple) else ()
    item = args[0] if args else None
    meta = get_args(item)[1:] if get_origin(item) is Annotated else ()
    lo = next((m.ge for f in meta for m in getattr(f, "metadata", [f]) if isinstance(m, annotated_types.Ge)), None)
    hi = next((m.le for f in meta for m in getattr(f, "metadata", [f]) if isinstance(m, annotated_types.Le)), None)
    if lo is None or hi is None:
        return ""
    unit = (info.json_schema_extra or {}).get("unit", "") if isinstance(info.json_schema_extra, dict) else ""
    return f" (allowed range [{lo:g}, {hi:g}]{' ' + unit if unit else ''})"
