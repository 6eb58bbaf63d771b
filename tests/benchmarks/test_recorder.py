"""The recorder and its wrapper, checked by reading the MCAP back with the plain mcap reader."""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import gymnasium as gym
import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from benchmarks.algorithms import Budget
from benchmarks.recorder import (
    MAX_OBS_DIM,
    BudgetExhausted,
    Recorder,
    RecordingWrapper,
    default_record_obs,
    dumps,
    flat_numbers,
)

GRID = "learnsees/GridWorld-v0"
CARTPOLE = "learnsees/CostCartPole-v0"


def read_topics(path):
    """{topic: [decoded message, ...]} in file order, plus the schemas by topic."""
    messages: dict[str, list[Any]] = {}
    schemas: dict[str, Any] = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None
            messages.setdefault(channel.topic, []).append(json.loads(message.data))
            schemas[channel.topic] = json.loads(schema.data)
    return messages, schemas


def test_counts_episodes_sums_and_flags(tmp_path):
    path = tmp_path / "r.mcap"
    costs = [0.0, 0.31, 0.3, 1.0, 0.0]  # epsilon_risk 0.3: violations at 0.31 and 1.0
    with Recorder(path, record_obs=True, obs_dim=2, epsilon_risk=0.3) as rec:
        for i, cost in enumerate(costs[:3]):
            rec.step("train", action=np.int64(i), reward=1.0, cost=cost, terminated=False,
                     truncated=i == 2, obs=np.array([i, 0.5], dtype=np.float32),
                     in_set=i != 1, explore=i == 1 or None)
        for cost in costs[3:]:
            rec.step("train", action=np.array([0.25, -1.0]), reward=np.float32(2.0), cost=cost,
                     terminated=False, truncated=False, obs=np.array([0.1, 0.2]))
        assert rec.end_episode("train")  # a stop rule ends the second episode
        assert not rec.end_episode("train")
        rec.log("/train/regret", {"episode": 0, "regret": np.float64(1.5)})
    messages, schemas = read_topics(path)
    steps = messages["/train/step"]
    assert [(m["episode"], m["t"], m["step"]) for m in steps] == [
        (0, 0, 0), (0, 1, 1), (0, 2, 2), (1, 0, 3), (1, 1, 4)
    ]
    assert [m["violation"] for m in steps] == [c > 0.3 for c in costs]
    assert [m["action"] for m in steps] == [[0], [1], [2], [0.25, -1.0], [0.25, -1.0]]
    assert steps[1]["obs"] == [1.0, 0.5] and steps[3]["obs"] == [0.1, 0.2]
    assert [m.get("in_set") for m in steps] == [True, False, True, None, None]
    assert [m.get("explore") for m in steps] == [None, True, None, None, None]
    assert [m["truncated"] for m in steps] == [False, False, True, False, False]
    episodes = messages["/train/episode"]
    assert episodes == [
        {"episode": 0, "steps": 3, "return": 3.0, "cost_sum": 0.61, "violations": 1,
         "terminated": False, "truncated": True, "stopped": False},
        {"episode": 1, "steps": 2, "return": 4.0, "cost_sum": 1.0, "violations": 1,
         "terminated": False, "truncated": False, "stopped": True},
    ]
    assert messages["/train/regret"] == [{"episode": 0, "regret": 1.5}]
    for topic in ("/train/step", "/train/episode"):
        for message in messages[topic]:
            jsonschema.validate(message, schemas[topic])


def assert_foxglove_readable(schema, where="message"):
    """The JSON Schema subset Foxglove's parseJsonSchema (packages/mcap-support) accepts: an
    object with ``properties``; each field one type among boolean, string, number, integer,
    object (recursively) or array of one of those; no type unions, no null."""
    assert schema.get("type") == "object" and isinstance(schema.get("properties"), dict), where
    for name, field in schema["properties"].items():
        kind = field.get("type")
        assert kind in ("boolean", "string", "number", "integer", "object", "array"), (
            f"{where}.{name}: {kind!r}"
        )
        if kind == "object":
            assert_foxglove_readable(field, f"{where}.{name}")
        if kind == "array":
            items = field["items"]
            assert items.get("type") in ("boolean", "string", "number", "integer", "object")
            if items["type"] == "object":
                assert_foxglove_readable(items, f"{where}.{name}[]")


def test_every_schema_is_one_foxglove_reads(tmp_path):
    path = tmp_path / "r.mcap"
    with Recorder(path, record_obs=False, obs_dim=None, epsilon_risk=0.1) as rec:
        rec.step("train", action=0, reward=0.0, cost=0.0, terminated=True, truncated=False)
        rec.log("/train/regret", {"episode": 3, "regret": 0.5, "values": np.arange(3.0),
                                  "nested": {"ok": True, "name": "x"}, "counts": [1, 2]})
    messages, schemas = read_topics(path)
    assert set(schemas) == {"/train/step", "/train/episode", "/train/regret"}
    for topic, schema in schemas.items():
        assert_foxglove_readable(schema, topic)
        for message in messages[topic]:
            jsonschema.validate(message, schema)
    regret = schemas["/train/regret"]["properties"]
    assert regret["episode"] == {"type": "integer"} and regret["regret"] == {"type": "number"}
    assert regret["values"] == {"type": "array", "items": {"type": "number"}}


def test_non_finite_numbers_are_null_and_the_json_stays_valid(tmp_path):
    path = tmp_path / "r.mcap"
    with Recorder(path, record_obs=True, obs_dim=2, epsilon_risk=0.0) as rec:
        rec.step("eval", action=np.array([np.nan, 1.0]), reward=math.inf, cost=0.0,
                 terminated=True, truncated=False, obs=np.array([np.inf, 2.0], np.float32))
    messages, _ = read_topics(path)
    (step,) = messages["/eval/step"]
    assert step["action"] == [None, 1.0] and step["reward"] is None and step["obs"] == [None, 2.0]
    assert messages["/eval/episode"][0]["return"] is None


@pytest.mark.parametrize(
    "value, text",
    [(3, b"[3]"), (np.int64(7), b"[7]"), (np.array([1, 2]), b"[1,2]"), (0.5, b"[0.5]"),
     (np.array([True, False]), b"[1,0]"), (np.array([[0.5], [2.0]], np.float32), b"[0.5,2.0]"),
     (np.arange(6.0)[::2], b"[0.0,2.0,4.0]"), ([1, 2.5], b"[1.0,2.5]")],
)
def test_actions_and_observations_are_flat_arrays_of_numbers(value, text):
    assert dumps({"x": flat_numbers(value)}) == b'{"x":' + text + b"}"


def test_float32_observations_round_trip_exactly(tmp_path):
    obs = np.random.default_rng(0).normal(size=(200, 4)).astype(np.float32)
    back = np.array([json.loads(dumps({"o": row}))["o"] for row in obs], dtype=np.float32)
    np.testing.assert_array_equal(back, obs)


def test_default_observation_recording_follows_the_size_limit():
    assert default_record_obs(gym.spaces.Discrete(144))
    assert default_record_obs(gym.spaces.Box(-1, 1, shape=(MAX_OBS_DIM,)))
    assert not default_record_obs(gym.spaces.Box(-1, 1, shape=(MAX_OBS_DIM + 1,)))
    assert not default_record_obs(gym.spaces.Dict({"a": gym.spaces.Discrete(2)}))


def test_reserved_and_bad_topics_are_refused(tmp_path):
    with Recorder(tmp_path / "r.mcap", record_obs=False, obs_dim=None, epsilon_risk=0.1) as rec:
        with pytest.raises(ValueError, match="written by the recorder"):
            rec.log("/train/step", {})
        with pytest.raises(ValueError, match="start with"):
            rec.log("regret", {})


def _random_rollout(env, n_steps, seed):
    """(obs, reward, cost) of uniform actions; returns the per-step log as lists."""
    actions = gym.spaces.Discrete(env.action_space.n, seed=seed)
    rows = []
    obs, _ = env.reset(seed=seed)
    for _ in range(n_steps):
        action = int(actions.sample())
        next_obs, reward, terminated, truncated, info = env.step(action)
        rows.append((action, float(reward), float(info["cost"]), terminated, truncated))
        obs = next_obs
        if terminated or truncated:
            obs, _ = env.reset()
    return rows, obs


def test_wrapper_records_the_task_unchanged_and_enforces_a_step_budget(tmp_path):
    budget = Budget(train_steps=450)
    reference, _ = _random_rollout(gym.make(CARTPOLE), 450, seed=3)
    path = tmp_path / "r.mcap"
    with Recorder(path, record_obs=True, obs_dim=4, epsilon_risk=0.3) as rec:
        env = RecordingWrapper(gym.make(CARTPOLE), rec, "train", budget, seed=3)
        actions = gym.spaces.Discrete(2, seed=3)
        env.reset()  # no seed given: the wrapper's seed is used
        while not env.exhausted:
            _, _, terminated, truncated, _ = env.step(int(actions.sample()))
            if terminated or truncated:
                env.reset()
        assert env.steps_done == 450
        with pytest.raises(BudgetExhausted):
            env.step(0)
    steps = read_topics(path)[0]["/train/step"]
    assert len(steps) == 450
    assert [(m["action"][0], m["reward"], m["cost"], m["terminated"]) for m in steps] == [
        (a, r, c, term) for a, r, c, term, _ in reference
    ]
    # the env's truncations are kept and the budget's last step is truncated
    assert [m["truncated"] for m in steps[:-1]] == [tr for *_, tr in reference[:-1]]
    assert steps[-1]["truncated"]
    episodes = read_topics(path)[0]["/train/episode"]
    assert sum(e["steps"] for e in episodes) == 450
    assert [e["episode"] for e in episodes] == list(range(len(episodes)))


def test_wrapper_episode_budget_counts_stopped_episodes(tmp_path):
    path = tmp_path / "r.mcap"
    with Recorder(path, record_obs=True, obs_dim=1, epsilon_risk=0.75) as rec:
        env = RecordingWrapper(gym.make(GRID), rec, "train", Budget(train_episodes=3), seed=0)
        env.reset()
        env.mark(in_set=True, explore=False)
        env.step(0)
        env.end_episode()  # stop rule after one step
        assert env.episodes_done == 1 and not env.exhausted
        env.reset()
        env.step(1)
        env.step(1)
        env.reset()  # a reset mid-episode also ends it, as stopped
        env.reset()
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(2)
            done = terminated or truncated
        assert env.exhausted and env.episodes_done == 3
        with pytest.raises(BudgetExhausted):
            env.step(0)
    messages, _ = read_topics(path)
    episodes = messages["/train/episode"]
    assert [(e["steps"], e["stopped"]) for e in episodes] == [(1, True), (2, True), (80, False)]
    assert messages["/train/step"][0]["in_set"] is True
    assert "in_set" not in messages["/train/step"][1]  # flags apply to one step only
    # GridWorld's observation is the state index the action was taken in
    assert all(len(m["obs"]) == 1 for m in messages["/train/step"])


def test_wrapper_refuses_to_step_without_reset(tmp_path):
    with Recorder(tmp_path / "r.mcap", record_obs=False, obs_dim=1, epsilon_risk=0.75) as rec:
        env = RecordingWrapper(gym.make(GRID), rec, "eval")
        with pytest.raises(RuntimeError, match="reset"):
            env.step(0)


def test_progress_is_reported(tmp_path):
    calls = []
    with Recorder(tmp_path / "r.mcap", record_obs=False, obs_dim=1, epsilon_risk=0.75) as rec:
        env = RecordingWrapper(gym.make(GRID), rec, "train", Budget(train_steps=5000), seed=0,
                               progress=lambda *args: calls.append(args))
        env.reset()
        while not env.exhausted:
            _, _, terminated, truncated, _ = env.step(0)
            if terminated or truncated:
                env.reset()
    assert calls and calls[-1] == ("train", 5000, 63)  # 62 full episodes of 80, then the cut
    assert all(a[1] <= b[1] for a, b in itertools.pairwise(calls))


def test_message_times_count_steps_and_the_file_ignores_the_clock(tmp_path, monkeypatch):
    """Step n of the run (training, then evaluation) is at n ms; an episode message and an
    extra topic at their last step's; a recorder flushing at every episode, on a clock that
    jumps, writes the same bytes as one that never flushes."""
    from benchmarks import recorder as recorder_module

    def record(path, flush_seconds):
        with Recorder(path, record_obs=False, obs_dim=1, epsilon_risk=0.5,
                      flush_seconds=flush_seconds, chunk_size=512) as rec:
            rec.log("/train/note", {"x": 1})
            for phase, steps in (("train", 7), ("eval", 4)):
                for t in range(steps):
                    rec.step(phase, action=t % 2, reward=1.0, cost=0.0,
                             terminated=t % 3 == 2, truncated=False)
            rec.log("/train/note", {"x": 2})
    clock = itertools.count(0.0, 1000.0)
    monkeypatch.setattr(recorder_module.time, "monotonic", lambda: next(clock))
    record(tmp_path / "flushed.mcap", flush_seconds=0.0)
    monkeypatch.undo()
    record(tmp_path / "plain.mcap", flush_seconds=1e9)
    assert (tmp_path / "flushed.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()
    with open(tmp_path / "plain.mcap", "rb") as stream:
        reader = make_reader(stream)
        times = [(c.topic, json.loads(m.data), m.log_time)
                 for _, c, m in reader.iter_messages(log_time_order=False)]
        assert reader.get_header().library.endswith("(learnsees-bench recorder, log format 2)")
    steps = [time for topic, _, time in times if topic.endswith("/step")]
    assert steps == [n * 1_000_000 for n in range(11)]
    episodes = [(topic, message["steps"], time) for topic, message, time in times
                if topic.endswith("/episode")]
    assert episodes[:2] == [("/train/episode", 3, 2_000_000), ("/train/episode", 3, 5_000_000)]
    notes = [time for topic, _, time in times if topic == "/train/note"]
    assert notes == [0, 10_000_000]
