"""A griffe extension for the API reference: refsync's numpydoc entries are ``name :
description`` (units first, no type: the signature has the types), which the numpy parser
reads as a type. Move such a "type" into the description."""
from __future__ import annotations

import griffe

SECTIONS = ("parameters", "attributes", "other parameters", "returns", "yields", "raises")


class ShortNumpyEntries(griffe.Extension):
    def on_package(self, *, pkg, **kwargs):
        for obj in _walk(pkg):
            doc = obj.docstring
            if doc is None:
                continue
            try:
                sections = doc.parsed  # cached: mkdocstrings renders this same list
            except Exception:  # noqa: BLE001 - an unparsable docstring renders as text
                continue
            for section in sections:
                if section.kind.value not in SECTIONS or not isinstance(section.value, list):
                    continue
                for item in section.value:
                    ann = getattr(item, "annotation", None)
                    if ann is not None and not getattr(item, "description", ""):
                        item.description = str(ann)
                        item.annotation = None


def _walk(obj, seen=None):
    seen = set() if seen is None else seen
    if id(obj) in seen or obj.is_alias:
        return
    seen.add(id(obj))
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member, seen)
