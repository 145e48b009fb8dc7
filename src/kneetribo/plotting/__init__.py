"""plotting layer of kneetribo."""
