"""cli layer of kneetribo."""
