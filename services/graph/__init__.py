"""The map knowledge graph (Cypher over the official ``neo4j`` driver): Neo4j 5 in
production, ArcadeDB over Bolt as the embedded default and in tests."""
