"""What to drive: a route's task (routes), the named scenarios and protocols (presets), the
honest train/test split (split) and a schedule's listings (schedule_report)."""
