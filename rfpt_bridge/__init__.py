"""rfpt_bridge."""
