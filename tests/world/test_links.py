"""avsignal.world.links: the lights' links, their internal lanes and foes, from the nets."""

import numpy as np

from avsignal.world.links import read_links
from avsignal.world.network import DEFAULT_NET_DIR, NET_FILE
from nets import four_arm_protected_left, t_junction


def test_the_built_in_nets_foes_are_the_crossing_pairs():
    links = read_links(DEFAULT_NET_DIR / NET_FILE)
    assert links.lights == ("C",) and links.offsets == (0,)
    # link j - 1 serves arm j: in{j} through the box's one internal lane
    assert links.incoming == {f"in{j}_0": (j - 1,) for j in range(1, 5)}
    assert sorted(links.internal.values()) == [0, 1, 2, 3]
    crossing = np.array([[(a - b) % 2 == 1 for b in range(4)] for a in range(4)])
    assert np.array_equal(links.foes, crossing)


def test_a_turn_split_at_an_internal_junction_is_one_link(tmp_path):
    links = read_links(four_arm_protected_left(tmp_path).net)
    # each left lane has one link with two internal lanes; the other lane straight + right
    by_link: dict[int, list[str]] = {}
    for lane, k in links.internal.items():
        by_link.setdefault(k, []).append(lane)
    lefts = [links.incoming[f"{a}_C_1"] for a in "NESW"]
    assert all(len(k) == 1 and len(by_link[k[0]]) == 2 for k in lefts)
    assert all(len(links.incoming[f"{a}_C_0"]) == 2 for a in "NESW")
    assert np.array_equal(links.foes, links.foes.T) and not links.foes.diagonal().any()


def test_a_t_junctions_left_turn_meets_the_straight_ahead_not_the_right_turn(tmp_path):
    links = read_links(t_junction(tmp_path).net)
    straight_w, left_s = links.incoming["E_C_0"]  # from the east: to W, to S (left)
    right_e, left_w = links.incoming["S_C_0"]  # from the south: to E (right), to W (left)
    right_s, straight_e = links.incoming["W_C_0"]  # from the west: to S (right), to E

    def foes(k):
        return set(np.flatnonzero(links.foes[k]).tolist())

    # it crosses the straight ahead and the other left, and merges with the right turn
    assert foes(left_s) == {straight_e, left_w, right_s}
    assert foes(straight_w) == {left_w}  # merging onto C_W
    assert foes(right_e) == {straight_e}  # merging onto C_E
    assert np.array_equal(links.foes, links.foes.T)
