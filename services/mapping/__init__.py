"""Map ingest: chart raster -> 1 m corridor cells -> terrain classes -> merged obstacle boxes.

The paper's "VLM-Assisted Semantic Mapping (ASV)": ``raster`` (georeferenced image, cell
grid), ``corridor`` (which cells to classify), ``chart_classifier`` / ``vlm`` (one interface,
:class:`classes.CellClassifier`), ``merge`` (rectangle cover + inflation), ``summary`` (terrain
text for the LLM), ``pipeline`` (the whole ingest), ``render`` / ``evaluation`` (chart-style
scenes with ground truth, the labelled evaluation set).
"""
