"""eventbot sim package."""
