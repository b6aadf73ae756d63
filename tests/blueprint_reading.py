"""Reading the default blueprint stored in a ``.rrd`` file back, as the viewer will see it.

The blueprint store holds one entity per container (``/container/<id>``: kind, contents,
active tab, visibility) and per view (``/view/<id>``: class, name, visibility, and its
``ViewContents`` query); ``/viewport`` names the root container.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rerun.chunk import RrdReader

#: `ContainerBlueprint:container_kind` codes.
TABS, HORIZONTAL, VERTICAL, GRID = 1, 2, 3, 4


@dataclass
class Node:
    """A container or a view of the blueprint."""

    path: str
    kind: int | str = 0  # a container kind code, or a view's class identifier
    name: str = ""
    contents: list[str] = field(default_factory=list)  # children, or a view's query
    active_tab: str | None = None
    visible: bool = True

    @property
    def is_view(self) -> bool:
        return self.path.startswith("view/")


@dataclass
class Blueprint:
    """The nodes of a stored blueprint and its root."""

    nodes: dict[str, Node]
    root: str

    @classmethod
    def read(cls, path: Path) -> Blueprint:
        """The one blueprint of the recording at ``path``."""
        reader = RrdReader(path)
        (store,) = reader.blueprints()
        fields: dict[str, dict[str, Any]] = {}
        for chunk in reader.stream(store=store).to_chunks():
            batch = chunk.to_record_batch()
            values = {c: batch.column(c).to_pylist()[-1] for c in batch.schema.names if ":" in c}
            fields.setdefault(chunk.entity_path.strip("/"), {}).update(values)
        nodes: dict[str, Node] = {}
        root = ""
        for entity, values in fields.items():
            if entity == "viewport":
                root = "container/" + str(uuid.UUID(bytes=bytes(values[
                    "ViewportBlueprint:root_container"][0])))  # fmt: skip
            elif entity.startswith("container/"):
                nodes[entity] = Node(
                    entity,
                    kind=values["ContainerBlueprint:container_kind"][0],
                    name=(values.get("ContainerBlueprint:display_name") or [""])[0],
                    contents=list(values.get("ContainerBlueprint:contents") or []),
                    active_tab=(values.get("ContainerBlueprint:active_tab") or [None])[0],
                    visible=(values.get("ContainerBlueprint:visible") or [True])[0],
                )
            elif entity.startswith("view/") and entity.count("/") == 1:
                query = fields.get(f"{entity}/ViewContents", {}).get("ViewContents:query", [])
                nodes[entity] = Node(
                    entity,
                    kind=values["ViewBlueprint:class_identifier"][0],
                    name=(values.get("ViewBlueprint:display_name") or [""])[0],
                    contents=list(query),
                    visible=(values.get("ViewBlueprint:visible") or [True])[0],
                )
        return cls(nodes, root)

    def views(self, *, shown_only: bool) -> list[Node]:
        """Every view under the root, or only those visible when the recording opens (in
        a Tabs container only the active tab's, the first by default)."""
        out: list[Node] = []

        def walk(key: str) -> None:
            node = self.nodes[key]
            if shown_only and not node.visible:
                return
            if node.is_view:
                out.append(node)
                return
            children = node.contents
            if shown_only and node.kind == TABS and children:
                children = [node.active_tab or children[0]]
            for child in children:
                walk(child)

        walk(self.root)
        return out

    def tabs(self) -> list[Node]:
        """The tabs of the root Tabs container, in order."""
        root = self.nodes[self.root]
        assert root.kind == TABS, root
        return [self.nodes[child] for child in root.contents]

    def views_of(self, key: str) -> list[Node]:
        """Every view under the container ``key``."""
        node = self.nodes[key]
        if node.is_view:
            return [node]
        return [view for child in node.contents for view in self.views_of(child)]
