"""The dataset format's constants (the layout is in ``docs/dataset.md``)."""

FORMAT = "tpil-multiview"
FORMAT_VERSION = 1
SPLITS = ("train", "test")
COMPRESSIONS = ("lzf", "gzip", "none")
