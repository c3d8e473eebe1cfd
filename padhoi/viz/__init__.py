"""Visual checks: the project's one video writer and matplotlib skeleton renderings."""
