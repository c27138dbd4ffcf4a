"""Knowledge-graph store for ingested maps, following ConceptGraphs' layout in the paper:

``(:Map {map_id})``, ``(:Cell {cell_id, ...record})`` with ``(:Cell)-[:IN_MAP]->(:Map)``,
``(:Cell)-[:ADJACENT]->(:Cell)`` (4-neighbours, one direction: lower id to higher), and
``(:Obstacle {obstacle_id, center, half, label})`` with ``(:Cell)-[:PART_OF]->(:Obstacle)`` and
``(:Obstacle)-[:IN_MAP]->(:Map)``. Writes are idempotent batched ``UNWIND ... MERGE``; a map
written again replaces its obstacles and updates its cells. Queries stay in the Cypher subset
that both Neo4j 5 and ArcadeDB's OpenCypher run (checked by the tests against ArcadeDB).
"""

from __future__ import annotations

from collections.abc import Iterable

import neo4j
from neo4j import GraphDatabase

BATCH = 1000
SCHEMA = (
    "CREATE CONSTRAINT map_id IF NOT EXISTS FOR (m:Map) REQUIRE m.map_id IS UNIQUE",
    "CREATE CONSTRAINT cell_id IF NOT EXISTS FOR (c:Cell) REQUIRE c.cell_id IS UNIQUE",
    "CREATE CONSTRAINT obstacle_id IF NOT EXISTS FOR (o:Obstacle) REQUIRE o.obstacle_id IS UNIQUE",
    "CREATE INDEX cell_map IF NOT EXISTS FOR (c:Cell) ON (c.map_id)",
    "CREATE INDEX obstacle_map IF NOT EXISTS FOR (o:Obstacle) ON (o.map_id)",
)


class GraphUnavailable(RuntimeError):  # noqa: N818 (service-level name)
    """The graph database cannot be reached or refused the write (reason in the message)."""


def _batches(rows: list, n: int = BATCH) -> Iterable[list]:
    for i in range(0, len(rows), n):
        yield rows[i : i + n]


class GraphStore:
    """Args: Bolt ``uri`` (``bolt://`` or ``neo4j://``), ``user``, ``password``, ``database``
    (None: the server's default)."""

    def __init__(
        self,
        uri: str,
        user: str,
        password: str,
        database: str | None = None,
        timeout_s: float = 10.0,
    ) -> None:
        self.uri = uri
        self.database = database
        # the driver retries transient failures for max_transaction_retry_time (default 30 s);
        # bounded here so a job or a readiness probe learns of an outage in seconds
        self._driver = GraphDatabase.driver(
            uri,
            auth=(user, password),
            connection_timeout=timeout_s,
            connection_acquisition_timeout=timeout_s,
            max_transaction_retry_time=timeout_s,
        )
        self._schema_done = False

    def close(self) -> None:
        self._driver.close()

    def _run(self, query: str, **params) -> list[dict]:
        try:
            records, _, _ = self._driver.execute_query(query, params, database_=self.database)
        except (neo4j.exceptions.ServiceUnavailable, neo4j.exceptions.AuthError, OSError) as exc:
            raise GraphUnavailable(f"graph database at {self.uri}: {exc}") from exc
        except neo4j.exceptions.Neo4jError as exc:
            raise GraphUnavailable(
                f"graph database at {self.uri} refused a query: {exc.code}: {exc.message}"
            ) from exc
        return [r.data() for r in records]

    def ping(self) -> str:
        """The server's agent string; raises :class:`GraphUnavailable`."""
        try:
            self._driver.verify_connectivity()
            return self._driver.get_server_info().agent
        except (neo4j.exceptions.Neo4jError, neo4j.exceptions.DriverError, OSError) as exc:
            raise GraphUnavailable(f"graph database at {self.uri}: {exc}") from exc

    def ensure_schema(self) -> None:
        if not self._schema_done:
            for q in SCHEMA:
                self._run(q)
            self._schema_done = True

    def write_map(self, map_id: str, props: dict, cells: list[dict], obstacles: list[dict]) -> dict:
        """Upsert one map. ``cells``: records with ``cell_id``, ``row``, ``col`` and scalar
        properties; ``obstacles``: ``{obstacle_id, center, half, label, cells: [cell_id]}``.
        Returns counts written."""
        self.ensure_schema()
        self._run("MERGE (m:Map {map_id: $map_id}) SET m += $props", map_id=map_id, props=props)
        rows = [{**c, "map_id": map_id} for c in cells]
        for b in _batches(rows):
            self._run(
                "UNWIND $rows AS r MERGE (c:Cell {cell_id: r.cell_id}) SET c += r "
                "WITH c MATCH (m:Map {map_id: $map_id}) MERGE (c)-[:IN_MAP]->(m)",
                rows=b,
                map_id=map_id,
            )
        index = {(c["row"], c["col"]): c["cell_id"] for c in cells}
        pairs = [
            [cid, index[(r + dr, c + dc)]]
            for (r, c), cid in index.items()
            for dr, dc in ((0, 1), (1, 0))
            if (r + dr, c + dc) in index
        ]
        for b in _batches(pairs):
            self._run(
                "UNWIND $pairs AS p MATCH (a:Cell {cell_id: p[0]}) "
                "MATCH (b:Cell {cell_id: p[1]}) MERGE (a)-[:ADJACENT]->(b)",
                pairs=b,
            )
        # obstacles are re-derived on every ingest: replace them
        self._run("MATCH (o:Obstacle {map_id: $map_id}) DETACH DELETE o", map_id=map_id)
        obs = [
            {
                "obstacle_id": o["obstacle_id"],
                "center": o["center"],
                "half": o["half"],
                "label": o["label"],
                "map_id": map_id,
            }
            for o in obstacles
        ]
        for b in _batches(obs):
            self._run(
                "UNWIND $rows AS r CREATE (o:Obstacle) SET o = r "
                "WITH o MATCH (m:Map {map_id: $map_id}) MERGE (o)-[:IN_MAP]->(m)",
                rows=b,
                map_id=map_id,
            )
        parts = [[cid, o["obstacle_id"]] for o in obstacles for cid in o["cells"]]
        for b in _batches(parts):
            self._run(
                "UNWIND $parts AS p MATCH (c:Cell {cell_id: p[0]}) "
                "MATCH (o:Obstacle {obstacle_id: p[1]}) MERGE (c)-[:PART_OF]->(o)",
                parts=b,
            )
        return {
            "cells": len(rows),
            "adjacent": len(pairs),
            "obstacles": len(obs),
            "part_of": len(parts),
        }

    def class_counts(self, map_id: str) -> dict[str, int]:
        rows = self._run(
            "MATCH (c:Cell {map_id: $map_id}) RETURN c.terrain_class AS cls, count(c) AS n",
            map_id=map_id,
        )
        return {r["cls"]: r["n"] for r in rows}

    def obstacles(self, map_id: str) -> list[dict]:
        """Obstacles of a map with the number of cells merged into each."""
        return self._run(
            "MATCH (o:Obstacle {map_id: $map_id}) "
            "OPTIONAL MATCH (c:Cell)-[:PART_OF]->(o) "
            "RETURN o.obstacle_id AS obstacle_id, o.center AS center, "
            "o.half AS half, o.label AS label, count(c) AS cells "
            "ORDER BY obstacle_id",
            map_id=map_id,
        )

    def neighbours(self, cell_id: str) -> list[str]:
        rows = self._run(
            "MATCH (c:Cell {cell_id: $id})-[:ADJACENT]-(d:Cell) RETURN d.cell_id AS id ORDER BY id",
            id=cell_id,
        )
        return [r["id"] for r in rows]

    def counts(self, map_id: str) -> dict[str, int]:
        """Nodes and relationships of one map (tests and the map's status)."""
        q = {
            "cells": "MATCH (c:Cell {map_id: $m}) RETURN count(c) AS n",
            "obstacles": "MATCH (o:Obstacle {map_id: $m}) RETURN count(o) AS n",
            "adjacent": "MATCH (a:Cell {map_id: $m})-[r:ADJACENT]->(:Cell) RETURN count(r) AS n",
            "part_of": "MATCH (c:Cell {map_id: $m})-[r:PART_OF]->(:Obstacle) RETURN count(r) AS n",
        }
        return {k: self._run(v, m=map_id)[0]["n"] for k, v in q.items()}

    def delete_map(self, map_id: str) -> None:
        self._run("MATCH (o:Obstacle {map_id: $m}) DETACH DELETE o", m=map_id)
        self._run("MATCH (c:Cell {map_id: $m}) DETACH DELETE c", m=map_id)
        self._run("MATCH (m:Map {map_id: $m}) DETACH DELETE m", m=map_id)
