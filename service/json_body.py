"""JSON bodies that are text, with each key once: a route class that refuses the others with a 422
naming the field, before the route's own parsing.

A lone UTF-16 surrogate escape such as ``"\\ud800"`` is valid JSON but not Unicode text: no
database stores it and no answer can encode it (it was a 500). An object that gives a key twice is
left undefined by JSON, and Python keeps the last silently (``{"id": "a", "id": "b"}`` registered
patient ``b``)."""

from __future__ import annotations

import json
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute


class JsonTextRoute(APIRoute):
    """Every router's route class (``APIRouter(route_class=JsonTextRoute)``)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def checked(request: Request) -> Response:
            ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
            if ctype == "application/json" or ctype.endswith("+json"):
                problem = json_problem(await request.body())  # the route's parsing reads it from the cache
                if problem is not None:
                    raise RequestValidationError([{"type": "value_error", "loc": ("body", *problem[0]),
                                                   "msg": problem[1], "input": None}])
            return await handler(request)

        return checked


class _Pairs(list[tuple[str, Any]]):
    """A JSON object as its (key, value) pairs, in order, repeats kept."""


def _shown(text: str) -> str:
    return text.encode("utf-8", "backslashreplace").decode("utf-8")[:64]


def json_problem(body: bytes) -> tuple[list[str | int], str] | None:
    """(where, what) of the first string that is no Unicode text or key given twice; None if
    there is none or the body is no JSON (the route's parsing then says so)."""
    try:
        doc = json.loads(body, object_pairs_hook=_Pairs)
    except (ValueError, RecursionError):
        return None

    def walk(v: Any, at: list[str | int]) -> tuple[list[str | int], str] | None:
        if isinstance(v, str) and not _is_text(v):
            return at, f"'{_shown(v)}' is not Unicode text (a lone UTF-16 surrogate escape)"
        if isinstance(v, _Pairs):
            seen: set[str] = set()
            for k, x in v:
                if not _is_text(k):
                    return [*at, _shown(k)], "this key is not Unicode text (a lone UTF-16 surrogate escape)"
                if k in seen:
                    return [*at, k], f"{k!r} is given twice in one object"
                seen.add(k)
                if (found := walk(x, [*at, k])) is not None:
                    return found
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if (found := walk(x, [*at, i])) is not None:
                    return found
        return None

    try:
        return walk(doc, [])
    except RecursionError:
        return None


def _is_text(s: str) -> bool:
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


