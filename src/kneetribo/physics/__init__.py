"""physics layer of kneetribo."""
