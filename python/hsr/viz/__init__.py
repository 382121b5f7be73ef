"""hsr.viz: Rerun recordings (.rrd) of every stage, to scrub a run step by step.

    from hsr.viz import Recorder
    with Recorder("run.rrd") as rec:
        env = rec.wrap(hsr.sim.NavEnv("camera90"))
        obs, info = env.reset(seed=0)
        for _ in range(50):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
    # then: rerun run.rrd

With the planner: ``hsr.rl.train(lambda: rec.wrap(make_env()), ..., on_step=rec.on_train_step)``
and ``hsr.rl.evaluate(policy, lambda: rec.wrap(make_env()), ..., on_step=rec.on_eval_step)``;
``hsr train|eval|demo --rrd PATH`` do that. Entity tree, timelines and costs: docs/recording.md.
"""

from hsr.viz.blueprint import default_blueprint
from hsr.viz.recording import SOURCE_CLASSES, STAGES, TIMELINES, RecordedEnv, Recorder, parse_stages

__all__ = ["Recorder", "RecordedEnv", "default_blueprint", "parse_stages", "STAGES", "TIMELINES", "SOURCE_CLASSES"]
