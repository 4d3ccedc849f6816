"""eventbot perception package."""
