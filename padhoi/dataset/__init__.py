"""The hybrid HOI dataset: per-frame diffusion features, the ``shards`` stage (Zarr v3 + Parquet),
real/sim mixing with object-level splits, and the windowed torch loader.

Modules: ``features`` (216+4 feature layout, canonicalisation, condition masks — pure numpy/torch),
``configuration_dataset`` (``ShardsConfig``, ``SplitConfig``), ``build`` (records → store),
``stage`` (``SHARDS_STAGE``), ``splits`` (mixing and seen/unseen splits), ``loader``
(``HOIWindowDataset``), ``store`` (reading a built dataset), ``cli`` (``padhoi dataset ...``).
"""
