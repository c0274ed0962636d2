"""dm_tasks — Turtlebot 3 and Scout mini as MuJoCo models in dm_control tracking tasks."""
