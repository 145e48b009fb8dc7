"""solvers layer of kneetribo."""
