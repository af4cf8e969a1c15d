"""The seeds ``global_random_seed`` runs: what ``KICKCTL_TESTS_GLOBAL_RANDOM_SEED`` may say."""

import pytest

from tests.support.seeds import ALL_SEEDS, DEFAULT_SEED, parse_seeds


@pytest.mark.parametrize("text,seeds", [(None, [DEFAULT_SEED]), ("", [DEFAULT_SEED]), (" 7 ", [7]),
                                        ("0-4", [0, 1, 2, 3, 4]), ("3-3", [3]), ("1,5-6,1", [1, 5, 6]),
                                        ("all", list(ALL_SEEDS)), ("ALL", list(ALL_SEEDS))])
def test_the_variable_names_one_seed_a_range_a_list_or_all(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["x", "4-2", "-1", "1-", "1.5"])
def test_a_bad_value_is_refused_naming_the_variable(text):
    with pytest.raises(ValueError, match="KICKCTL_TESTS_GLOBAL_RANDOM_SEED"):
        parse_seeds(text)


def test_a_test_asking_for_the_fixture_gets_each_seed(global_random_seed):
    assert global_random_seed in parse_seeds(__import__("os").environ.get("KICKCTL_TESTS_GLOBAL_RANDOM_SEED"))
