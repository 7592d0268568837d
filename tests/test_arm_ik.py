"""The PR2 arm's closed-form IK against Drake's forward kinematics of our URDF, and the inverse-reachability table."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tai_drake.model_paths import models_root
from tai_drake.world import pr2
from tai_drake.world.arm_ik import ArmChain, ArmModelMismatch, chain_from_urdf, nearest_turn

CHAINS = {side: chain_from_urdf(side) for side in pr2.SIDES}


def _plant():
    from pydrake.multibody.plant import MultibodyPlant

    from tai_drake.model_paths import offline_parser

    plant = MultibodyPlant(0.0)
    (robot,) = offline_parser(plant).AddModels(url=pr2.PR2_URDF_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(pr2.BASE_ORIGIN, robot))
    plant.Finalize()
    return plant, robot


PLANT, ROBOT = _plant()
CONTEXT = PLANT.CreateDefaultContext()


def _plant_tool_in_torso(side: str, q: np.ndarray) -> np.ndarray:
    """Drake's pose of the tool frame in the torso-lift frame for arm joints ``q``."""
    for j, v in zip(pr2.arm_joints(side), q, strict=True):
        PLANT.GetJointByName(j, ROBOT).set_angle(CONTEXT, float(v))
    return PLANT.CalcRelativeTransform(CONTEXT, PLANT.GetFrameByName("torso_lift_link", ROBOT),
                                       PLANT.GetFrameByName(pr2.tool_frame(side), ROBOT)).GetAsMatrix4()


def _within_limits(chain: ArmChain):
    lo = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    hi = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    return st.tuples(*[st.floats(float(a) + 1e-3, float(b) - 1e-3) for a, b in zip(lo, hi, strict=True)])


@settings(max_examples=150, deadline=None)
@given(side=st.sampled_from(pr2.SIDES), data=st.data())
def test_every_configuration_is_recovered_and_every_solution_reproduces_the_pose(side, data):
    """Random joints -> Drake's forward kinematics -> the closed form: with the true pan among the pan values
    one solution is the configuration itself (rolls up to whole turns, 1e-7 rad), and every solution returned,
    over the whole pan grid too, puts Drake's tool frame on the pose to 1e-9 and is within the joint limits."""
    chain = CHAINS[side]
    q = np.array(data.draw(_within_limits(chain)))
    X = _plant_tool_in_torso(side, q)
    pans = np.append(chain.pan_grid(16), q[0])
    sols, valid = chain.solve(X[None], pans)
    assert valid[0, -1].any()
    found = nearest_turn(sols[0, -1][valid[0, -1]], q, ~np.isfinite(chain.lower))
    assert np.min(np.abs(found - q).max(axis=1)) < 1e-7
    for qs in sols[0][valid[0]]:
        assert np.abs(_plant_tool_in_torso(side, qs) - X).max() < 1e-9
        assert chain.within_limits(qs)


def test_a_pose_out_of_reach_has_no_solution():
    chain = CHAINS["r"]
    far = np.eye(4)
    far[:3, 3] = [1.5, -0.2, 0.0]  # 1.5 m from the shoulder: the arm spans 1.0 m
    assert not chain.solve(far[None], chain.pan_grid(32))[1].any()


def test_the_chain_is_read_from_the_urdf_and_a_changed_arm_is_refused(tmp_path):
    """Offsets come from the plant: a longer forearm is solved exactly; an elbow offset sideways (axes that no
    longer meet) is refused at load with a message, not answered wrongly."""
    from pydrake.multibody.plant import MultibodyPlant

    from tai_drake.model_paths import offline_parser

    urdf = (models_root() / "models" / "pr2" / "pr2.urdf").read_text()

    def load(text: str):
        path = tmp_path / f"pr2_{abs(hash(text))}.urdf"
        path.write_text(text)
        plant = MultibodyPlant(0.0)
        (robot,) = offline_parser(plant).AddModels(str(path))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(pr2.BASE_ORIGIN, robot))
        plant.Finalize()
        return plant, robot

    wrist = re.compile(r'(<joint name="r_wrist_flex_joint".*?<origin xyz=")0\.321 0 0(")', re.S)
    longer, n = wrist.subn(r"\g<1>0.35 0 0\2", urdf)
    assert n == 1
    chain = ArmChain.from_plant(*load(longer), "r")
    assert chain.a3 == pytest.approx(0.35, abs=1e-12)
    elbow = re.compile(r'(<joint name="r_elbow_flex_joint".*?<origin xyz=")0\.4 0 0(")', re.S)
    sideways, n = elbow.subn(r"\g<1>0.4 0.02 0\2", urdf)
    assert n == 1
    with pytest.raises(ArmModelMismatch, match="not along x"):
        ArmChain.from_plant(*load(sideways), "r")


def test_the_inverse_reachability_table_proposes_a_reaching_base_for_random_poses():
    """200 random tool poses the arm reaches from some base: among the table's proposals there is a base from
    which the closed form reaches the pose exactly, for at least 99% of them; the heading convention turns with
    the world (``heading(Rz(a) R) = heading(R) + a``)."""
    from scipy.spatial.transform import Rotation

    from tai_drake.poses import invert, wrap_angle
    from tai_drake.world.reachability import InverseReachability, ReachabilityConfig, heading

    chain = CHAINS["r"]
    table = InverseReachability.build(chain, ReachabilityConfig(samples=300_000))
    rng = np.random.default_rng(7)
    R = Rotation.random(100, random_state=3).as_matrix()
    a = rng.uniform(-np.pi, np.pi, 100)
    Rz = Rotation.from_euler("z", a[:, None]).as_matrix()
    assert np.abs(wrap_angle(heading(Rz @ R) - heading(R) - a)).max() < 1e-9
    lo = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    hi = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    reached = 0
    for _ in range(200):
        q, lift = rng.uniform(lo, hi), rng.uniform(0.0, 0.31)
        b = rng.uniform([-2, -2, -np.pi], [2, 2, np.pi])
        X_WB = np.eye(4)
        X_WB[:3, :3], X_WB[:2, 3] = Rotation.from_euler("z", b[2]).as_matrix(), b[:2]
        X = X_WB @ chain.tool_in_footprint(q[None], np.array([lift]))[0]
        props = table.propose(X, chain.torso_in_footprint(np.array([lift]))[:, 2, 3], np.array([lift]))
        if not len(props):
            continue
        c, s = np.cos(props.bases[:, 2]), np.sin(props.bases[:, 2])
        T = np.repeat(np.eye(4)[None], len(props), axis=0)
        T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
        T[:, :2, 3] = props.bases[:, :2]
        X_TG = invert(T @ chain.torso_in_footprint(props.lifts)) @ X
        reached += bool(chain.solve(X_TG, props.pans[:, None] + np.linspace(-0.1, 0.1, 3))[1].any())
    assert reached >= 198


def test_the_table_is_deterministic_and_keyed_by_the_urdf(monkeypatch, tmp_path):
    from tai_drake.world import reachability
    from tai_drake.world.reachability import InverseReachability, ReachabilityConfig, table_key

    cfg = ReachabilityConfig(samples=50_000)
    a = InverseReachability.build(CHAINS["l"], cfg)
    b = InverseReachability.build(CHAINS["l"], cfg)
    assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.cell_start, b.cell_start)
    a.save(tmp_path / "t.npz")
    c = InverseReachability.load(tmp_path / "t.npz")
    assert np.array_equal(a.offsets, c.offsets) and c.config == cfg
    key = table_key("l", cfg)
    fake = tmp_path / "root"
    (fake / "models" / "pr2").mkdir(parents=True)
    (fake / "models" / "pr2" / "pr2.urdf").write_text("<robot/>")
    monkeypatch.setattr(reachability, "models_root", lambda: fake)
    assert table_key("l", cfg) != key
