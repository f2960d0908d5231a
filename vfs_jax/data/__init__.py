"""Datasets the learners read: skill-transition shards on disk (`shards`) and their table-top collector
(`collect`)."""
