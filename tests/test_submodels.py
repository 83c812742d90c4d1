"""Table I as data, the derived pair list, and the mirror symmetry of our URDF."""

import json
import os

import numpy as np
import pytest

from sca_gym import SUBMODELS, submodel
from sca_gym.collision_pairs import PAIRS_FILE, adjacency, load_pairs, model_dir
from sca_gym.submodels import LINK_GROUPS
from sca_gym.symmetry import TOLERANCE, load_symmetry, mirror_errors


def test_table_one_dimensions():
    assert [sm.dim for sm in SUBMODELS] == [14, 16, 16, 10, 16, 16, 10, 12, 9, 9]
    assert [sm.mirror_of for sm in SUBMODELS] == [None, None, None, None, 3, 2, 4, None,
                                                  None, 9]
    assert sum(sm.learned for sm in SUBMODELS) == 6


def test_features_keep_joint_order(robot):
    for sm in SUBMODELS:
        assert list(sm.features) == sorted(sm.features)
        assert tuple(robot.joint_names[i] for i in sm.features) == sm.joints


def test_mirror_map_flips_torso_roll_and_yaw_only():
    perm, flip = submodel(5).mirror_map
    partner = submodel(3)
    assert [partner.joints[i] for i in np.flatnonzero(flip)] == ["torso_roll", "torso_yaw"]
    for i, j in enumerate(perm):
        assert submodel(5).joints[j].removeprefix("l_").removeprefix("r_") == \
            partner.joints[i].removeprefix("l_").removeprefix("r_")
    perm, flip = submodel(2).mirror_map
    assert list(perm) == list(range(16)) and not flip.any()


def test_unknown_submodel():
    for bad in (0, 11, "3"):
        with pytest.raises(ValueError, match="1 to 10"):
            submodel(bad)


def test_pair_file_is_consistent_with_the_urdf(robot):
    with open(os.path.join(model_dir(robot), PAIRS_FILE)) as fh:
        report = json.load(fh)
    why = adjacency(robot)
    pairs = load_pairs(robot)
    for sm in SUBMODELS:
        entry = report["submodels"][str(sm.number)]
        checked = {tuple(p["pair"]) for p in entry["checked"]}
        excluded = {tuple(p["pair"]): p["reason"] for p in entry["excluded"]}
        # every candidate is either checked or excluded with a reason
        assert checked | set(excluded) == set(sm.candidate_pairs())
        assert not checked & set(excluded)
        assert all(reason for reason in excluded.values())
        # no adjacent pair is checked; every adjacent candidate is excluded as such
        for a, b in checked:
            assert why(a, b) is None
        for (a, b), reason in excluded.items():
            if why(a, b):
                assert reason.startswith("adjacent")
        assert set(pairs[sm.number]) == checked
    # the shoulder and hip links joined by fixed joints are one body
    assert why("r_shoulder_3", "r_upper_arm").startswith("adjacent: same rigid body")
    assert why("l_ankle_2", "l_foot").startswith("adjacent: same rigid body")
    assert why("chest", "l_hand") is None


def test_pairs_for_other_meshes_are_refused(robot, tmp_path):
    with open(os.path.join(model_dir(robot), PAIRS_FILE)) as fh:
        report = json.load(fh)
    report["model_hash"] = "0" * 64
    path = tmp_path / "pairs.json"
    path.write_text(json.dumps(report))
    with pytest.raises(ValueError, match="hash mismatch"):
        load_pairs(robot, str(path))
    report["robot_model"] = "iCubGenova04"
    path.write_text(json.dumps(report))
    with pytest.raises(ValueError, match="iCubGenova04"):
        load_pairs(robot, str(path))
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        load_pairs(robot, str(path))


def test_link_groups_cover_every_collision_link(robot):
    grouped = {link for group in LINK_GROUPS.values() for link in group}
    assert grouped == set(robot.collision_links)


def test_mirror_symmetry_matches_the_committed_verdict(robot):
    """d_k(mirror(q)) = d_partner(k)(q) on 300 random postures, to 1 mm, or the shipped
    symmetry report says the URDF is not symmetric and ten networks are learned."""
    report = load_symmetry(robot)
    assert report["model_hash"] == robot.model_hash
    err = mirror_errors(robot, robot.sample(300, np.random.default_rng(123)))
    symmetric = err.max() <= TOLERANCE
    assert symmetric == report["symmetric"]
    assert report["networks"] == (6 if symmetric else 10)
    # A wrong mirror map would give errors of centimetres: the map itself is right.
    assert np.percentile(err, 99) < 2e-3
    assert err.max() < 1e-2
