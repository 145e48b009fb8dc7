"""stages layer of kneetribo."""
