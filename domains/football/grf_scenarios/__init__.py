"""GRF scenario modules (``build_scenario(builder)``) of the tasks GRF does not ship.

GRF imports a scenario as ``gfootball.scenarios.<name>``; :mod:`domains.football.grf` puts these
modules under that name in ``sys.modules`` (nothing is written into gfootball's installed package).
"""
