"""``fgs loop`` and ``fgs tune``: the fine-guidance loop's linear model (python-control), its margins and
Bode figure, the sensitivity measured on a broadband run, and PI gains tuned under margin constraints.

ROS-free (``.importlinter``): it builds on the core (scenario, models, engine), and on the graph
starter only to run a scenario on the node graph.
"""
