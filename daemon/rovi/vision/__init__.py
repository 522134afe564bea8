"""Vision: one module per detector, the detector registry and the worker pool."""
