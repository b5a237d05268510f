"""Longest test files first: with two xdist workers taking whole files (``--dist loadfile``), the last
files to start are then short ones and both workers finish at about the same time."""

LONGEST_FIRST = [
    "test_maddpg.py", "test_semdiv_offline.py", "test_semdiv.py", "test_training_loop.py", "test_ppo.py",
    "test_vdn.py", "test_env_api.py", "test_reward_compiler.py", "test_cut_campaign.py", "test_wrappers.py",
]


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order kept within a file
