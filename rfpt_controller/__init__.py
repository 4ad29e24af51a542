"""rfpt_controller."""
