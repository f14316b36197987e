"""The automatic expert driver: a perpendicular reverse-in planner and a tracking controller.

    from controls.expert import Expert, simulate_route
    expert = Expert(spec, "2-3", lot.start_pose("2-3", -8.0), style="gen2")
    cmd = expert.act(state, t)       # 10 Hz, true ego state -> quantised Command
    label = expert.label(state)      # 10 Hz, any state: what the expert would command now
    result = simulate_route(spec, "2-3", start, style="gen1")   # kinematic dry run

See docs/expert.md.
"""

from controls.expert.driver import Expert, ExpertDriver, style_speeds
from controls.expert.planner import Plan, PlanningError
from controls.expert.simulate import SimulatedRoute, simulate_route
from controls.expert.styles import STYLES, ExpertStyle, TurnShape, UnknownStyleError, get_style

__all__ = ["Expert", "ExpertDriver", "Plan", "PlanningError", "SimulatedRoute",
           "simulate_route", "STYLES", "ExpertStyle", "TurnShape", "UnknownStyleError",
           "get_style", "style_speeds"]
