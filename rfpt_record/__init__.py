"""rfpt_record."""
