"""rfpt_sim."""
