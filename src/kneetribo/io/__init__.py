"""io layer of kneetribo."""
