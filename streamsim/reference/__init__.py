"""numpy reference implementations, one module per family of passes."""
