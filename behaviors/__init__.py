"""eventbot behaviors package."""
