import os

# Compile the tests' programs with XLA's backend (LLVM) optimisation level 0: the same programs
# (every XLA graph optimisation still runs), less optimised machine code, and less time for the
# suite, which is mostly compilation (875-1024 s in three runs against 1041 s, 2 cores).
# JAXROD_TEST_XLA_OPT=default compiles as users' runs do; another value sets that level. Set
# before JAX starts its CPU backend; child processes (CLI, multi-process tests) inherit it.
_OPT = os.environ.get("JAXROD_TEST_XLA_OPT", "0").strip()
if _OPT != "default" and not (_OPT.isdigit() and int(_OPT) <= 3):
    raise ValueError(f"`JAXROD_TEST_XLA_OPT` must be 'default' or 0-3, got {_OPT!r}.")
if _OPT != "default" and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_backend_optimization_level={int(_OPT)}"
    ).strip()

import jax  # noqa: E402

from jaxrod.io import fast_cpu_compilation  # noqa: E402

# XLA's classic CPU loop emitters, as the command line compiles (`jaxrod.io.fast_cpu_compilation`):
# the suite, mostly compilation, takes about 0.6 of the time (a 10-module subset, 2 cores, with
# the shared cache below: 672 s -> 409 s). JAXROD_TEST_EMITTERS=fusion compiles with XLA's default
# emitters, as a Python user's process does without `jaxrod.io.configure_application`.
_EMITTERS = os.environ.get("JAXROD_TEST_EMITTERS", "classic").strip()
if _EMITTERS not in ("classic", "fusion"):
    raise ValueError(f"`JAXROD_TEST_EMITTERS` must be 'classic' or 'fusion', got {_EMITTERS!r}.")
if _EMITTERS == "classic":
    fast_cpu_compilation()

# the command line's persistent compilation cache stays out of the tests
os.environ.setdefault("JAXROD_CACHE_DIR", "off")

# One JAX persistent compilation cache for the run, shared by its workers (pytest-xdist starts
# them with the controller's environment) and emptied at its end (`pytest_sessionfinish`): a
# program compiled by one test module is read by the next that needs it, since the modules drop
# their compiled programs (`_release_compiled_programs`). Each run starts empty, as a user's first
# run does; the key covers the XLA flags above. A file lock around every read and write (JAX's
# LRU cache takes one when its size is bounded: `filelock`) keeps a worker from reading an entry
# the other is still writing. JAXROD_TEST_CACHE=off compiles everything in every module.
_CACHE_ENV = "JAXROD_TEST_CACHE_DIR"
_CACHE = os.environ.get("JAXROD_TEST_CACHE", "on").strip()
if _CACHE not in ("on", "off"):
    raise ValueError(f"`JAXROD_TEST_CACHE` must be 'on' or 'off', got {_CACHE!r}.")
_OWN_CACHE = False
try:  # without the lock (the test extras not installed) the cache stays off
    import filelock  # noqa: F401
except ImportError:
    _CACHE = "off"
if _CACHE == "on":
    if _CACHE_ENV not in os.environ:  # the controller (or a run without workers)
        import tempfile

        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="jaxrod-tests-xla-")
        _OWN_CACHE = True
    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    jax.config.update("jax_compilation_cache_max_size", 16 << 30)  # bounded: reads are locked

# float64 for accuracy: enabled here, at the application edge, never inside the library.
jax.config.update("jax_enable_x64", True)
# as diffrax's tests do: an implicit broadcast between arrays of different ranks is a bug
jax.config.update("jax_numpy_rank_promotion", "raise")


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module: a long run compiles thousands, and each
    holds memory mappings (the kernel allows 65530 per process; beyond, XLA's compiler crashes)."""
    yield
    jax.clear_caches()


#: The fast tier (`python -m pytest -m "not slow"`, CONTRIBUTING.md) leaves out the tests listed
#: here (by module and function name: every parametrisation, or one as `name[id]`) besides those
#: marked
#: `@pytest.mark.slow` in their modules: the ones that compile large programs (a fit, a sweep,
#: gradients through whole trajectories, many scenes), start processes that compile their own, or
#: drive a browser. Each module keeps fast tests of its own. CI runs them, but for `FULL`'s.
#: `tests/test_architecture.py` checks that every name listed exists.
SLOW = {
    "test_damped": (  # each compiles its complex solves (10-20 s under load)
        "test_peaks_finite_and_falling_with_drag",
        "test_damped_modes_closed_form",
        "test_damped_modes_tapered_rod_counted",
        "test_modes_command_in_a_medium",
        "test_damped_modes_of_the_seed_model_with_varying_density",
    ),
    "test_fit_medium": (  # fits and gradients through the complex solves
        "test_nondimensionalisation_is_exact_in_a_medium",
        "test_stiffness_of_a_hinged_heave_filament_is_recovered",
    ),
    "test_bad_input": (
        "test_blowup_is_reported",
        "test_large_but_finite_growth_is_not_trusted",
        "test_bad_input_raises_value_error_naming_it[radius-nan-somewhere]",
        "test_bad_input_raises_value_error_naming_it[density-nan-somewhere]",
    ),
    "test_batch": (
        "test_batch_equals_a_loop",
        "test_member_unresolved_at_the_batch_panels_is_rerun_or_marked",
        "test_default_points_follow_each_members_length",
        "test_sharded_over_four_devices_equals_one_device",
        "test_refinement_chooses_the_rule_before_any_frame_is_evaluated",
    ),
    "test_browser": (
        "test_frames_match_the_run",
        "test_canvas_changes_between_frames_and_keys_play",
        "test_hover_shows_s_theta_kappa",
        "test_zoom_keeps_equal_aspect_and_the_point_under_the_mouse",
        "test_screenshot_of_the_first_frame_puts_the_rod_where_the_arrays_say",
        "test_fit_report_loads_and_shows_its_table",
        "test_sweep_cell_click_shows_tip_path_and_validity",
        "test_run_page_loads_without_console_errors",
        "test_invalid_run_is_shown_invalid_in_red",
    ),
    "test_bvp": ("test_tapered_bvp_against_reference", "test_prefix_bvp_at_the_base_point",),
    "test_cli": (
        "test_mp4_and_gif_have_the_requested_frames",
        "test_simulate_writes_npz_gif_and_png",
    ),
    "test_compile_flags": ("test_the_application_compiles_with_the_option_and_computes_the_same",),
    "test_consistent": (
        "test_double_tapered_table",
        "test_cone_and_wedge_closed_form",
        "test_modes_orthogonal_for_tapered_rod",
        "test_seed_is_the_constant_density_case",
        "test_driven_rod_against_physical_solve",
        "test_scene_file_and_modes_command",
        "test_fit_recovers_a_consistent_rod",
        "test_batches_and_sweeps_of_consistent_rods",
        "test_fitting_nondimensionalisation_is_exact_for_the_consistent_model",
    ),
    "test_derived": (
        "test_the_prefix_squarings_of_each_scene_are_its_own",
        "test_an_unhashable_scheme_is_built_each_time_and_simulates",
    ),
    "test_docs": (
        "test_examples",
        "test_readme",
        "test_site_documents_every_public_name",
        "test_site_has_the_notebooks",
        "test_docstring_examples[jaxrod._simulate]",
        "test_docstring_examples[jaxrod.modal._roots]",
        "test_docstring_examples[jaxrod.batch._batch]",
        "test_docstring_examples[jaxrod.modal._natural]",
        "test_docstring_examples[jaxrod._propulsion]",
    ),
    "test_expm": (
        "test_reverse_and_forward_derivatives_match_scipy_frechet",
        "test_linearize_under_vmap_equals_the_gradient",
        "test_vmapped_gradient_equals_a_loop",
        "test_second_derivatives_in_every_order_agree_with_differences",
    ),
    "test_fit_batch": (
        "test_batch_fit_recovers_each_target_and_reports_a_broken_one",
        "test_missing_compiled_code_is_not_recorded_as_the_targets_failure",
        "test_both_schedules_are_each_target_alone",
    ),
    "test_fitting": (
        "test_synthetic_recovery_from_centerlines",
        "test_lm_method_reaches_the_least_squares_optimum",
        "test_jitted_steps_compile_once",
        "test_loss_gradient_against_finite_differences",
        "test_resume_matches_an_uninterrupted_fit",
        "test_nan_steps_are_rejected",
        "test_cli_end_to_end_and_round_trip",
        "test_tip_only_recovery_where_identifiable",
        "test_very_stiff_rod_is_flagged",
        "test_interrupted_anywhere_resumes_to_the_uninterrupted_fit",
        "test_cli_resumes_says_so_and_refuses_another_fit_without_force",
    ),
    "test_fuzz": (
        "test_simulating_random_scenes_gives_a_valid_result_or_says_why",
        "test_random_option_values_run_or_are_refused_by_name",
        "test_simulate_writes_npz_and_png_with_the_umask",
        "test_expression_profiles_are_proved_or_refused_with_the_point",
    ),
    "test_gradients": ("test_gradients",),
    "test_hostile_paths": (
        "test_a_fit_keeps_a_result_of_other_inputs",
        "test_a_batch_resumed_in_another_order_resumes_each_target_from_its_own_state",
        "test_a_batch_fit_keeps_a_batch_of_other_inputs",
        "test_a_batch_members_seconds_add_up_to_its_phases",
    ),
    "test_hostile_sweep": (
        "test_a_deleted_or_corrupted_block_is_found_and_computed_again",
        "test_the_fingerprint_covers_the_comparison_file",
    ),
    "test_html": ("test_simulate_html_and_view_of_the_saved_run",),
    "test_driven_loaded_ends": (
        "test_simulate_bvp_path_closed_form",
        "test_scene_file_loaded_and_hinged_ends",
        "test_command_line_accepts_loaded_ends",
    ),
    "test_loaded_ends": (
        "test_spring_hinged_base_closed_form",
        "test_modes_with_tip_mass_orthogonal",
        "test_tip_mass_closed_form",
    ),
    "test_memory": ("test_frames_in_chunks_equal_frames_at_once",),
    "test_medium": ("test_gradients_of_thrust_against_finite_differences",),
    "test_medium_outputs": (  # each compiles propulsion's program or a CLI run (20-100 s loaded)
        "test_power_balance_holds_to_its_tolerance",
        "test_a_broken_balance_is_flagged",
        "test_an_under_resolved_balance_is_flagged",
        "test_simulate_prints_and_writes_thrust_power_sp",
        "test_sweep_over_normal_drag_stores_propulsion",
        "test_a_turned_and_moved_base_changes_nothing_but_the_force_direction",
    ),
    "test_medium_models": (  # each compiles complex solves of its own (30-140 s at load 12)
        "test_seed_is_the_consistent_model_at_constant_density[pitch-pinned]",
        "test_seed_is_the_consistent_model_at_constant_density[hinged-heave-free]",
        "test_seed_varying_density_free_tip_has_no_moment",
        "test_initial_value_mode_is_the_bvp_it_starts[consistent]",
        "test_batch_of_media_is_each_alone",
        "test_tapered_rod_in_a_medium_against_the_scipy_reference",
    ),
    "test_modes": (
        "test_variable_rods_against_independent_reference",
        "test_frequency_gradients_by_the_implicit_function_theorem",
        "test_driven_rod_just_off_resonance_takes_the_mode_shape",
    ),
    "test_modes_cli": ("test_modes_command_end_to_end",),
    "test_notebooks": ("test_pair_in_sync_executed_and_small",),
    "test_pair_up": (
        "test_a_sweep_block_is_the_same_paired_or_not",
        "test_a_paired_batch_simulates_each_member_as_alone",
    ),
    "test_compile_cache": (
        "test_an_entry_of_one_setting_is_never_used_under_another",
        "test_missing_compiled_code_reruns_once_without_the_cache",
    ),
    "test_compile_count": (
        "test_a_new_scene_compiles_its_two_stages_and_a_changed_constant_none",
        "test_a_fit_compiles_its_step_once",
        "test_another_target_of_the_same_shapes_compiles_nothing",
    ),
    "test_quadrature": (
        "test_error_estimate_covers_every_prefix",
        "test_quadrature_convergence_order",
    ),
    "test_reference": (
        "test_tapered_rod_against_reference",
        "test_appendix_amplitude_against_reference",
    ),
    "test_render": ("test_gif_frames_are_the_redrawn_pictures",),
    "test_scenes": ("test_every_preset_loads_and_runs",),
    "test_solver": (
        "test_rows_of_the_fundamental_matrix_are_its_rows",
        "test_an_exhausted_interpolant_budget_falls_back_or_is_reported",
        "test_unrolled_dopri8_is_diffrax_dopri8s_method",
        "test_the_kept_interpolant_gives_the_point_by_point_values",
        "test_simulate_under_jit_with_the_default_points_and_frames",
    ),
    "test_spectral": (
        "test_spectral_equals_direct",
        "test_spectral_against_the_reference",
        "test_bessel_series_and_sampling_agree",
        "test_auto_under_a_transformation",
        "test_finite_means_every_output_is_finite",
        "test_auto_chooses_and_says_so",
        "test_too_few_samples_are_flagged",
        "test_bessel_values",
    ),
    "test_stopped_member": ("test_active_members_compute_what_they_compute_alone",),
    "test_stress": (
        "test_inside_the_model_is_valid_and_right",
        "test_blowup_is_flagged",
        "test_no_valid_but_wrong_on_a_grid_corner",
        "test_prefix_on_the_appendix_rod_is_flagged",
    ),
    "test_superposition": ("test_two_modes_sharing_one_m", "test_two_modes_superpose",),
    "test_sweep": (
        "test_every_cell_equals_a_direct_simulation",
        "test_interrupted_sweep_resumes_to_the_same_store",
        "test_the_probe_cells_ride_in_the_first_block_call",
        "test_two_processes_on_localhost_write_the_store_of_one",
        "test_the_rule_is_the_fewest_panels_resolving_every_probe",
        "test_cli_sweep_plot_refusals_and_force",
    ),
    "test_vmap": (
        "test_vmap_over_scenes_equals_a_loop",
        "test_vmap_over_time_grids_equals_a_loop",
        "test_vmap_over_points_and_default_points_under_a_traced_length",
    ),
}


#: The full tier (`python -m pytest --full`) adds the tests listed here, which CI (`.ci/run`,
#: the README's test command) skips to stay within its 15 minutes: the heaviest of the slow
#: tests, each of which repeats what a cheaper test of its module already checks at a larger
#: size or through another entry point (a whole fit, a sweep through the command line, a batch
#: of many scenes). Every test that compares against a published table or a closed form stays
#: in CI. Listed like `SLOW`; `tests/test_architecture.py` checks that every name exists.
FULL = {
    "test_batch": (
        "test_member_unresolved_at_the_batch_panels_is_rerun_or_marked",
        "test_sharded_over_four_devices_equals_one_device",
        "test_default_points_follow_each_members_length",
        "test_batch_equals_a_loop[prefix]",  # [continuous] stays in CI
    ),
    "test_compile_flags": ("test_the_application_compiles_with_the_option_and_computes_the_same",),
    # in the CI tier's whole run the second fit compiled one-operation programs (its docstring)
    "test_compile_count": ("test_another_target_of_the_same_shapes_compiles_nothing",),
    "test_consistent": (
        "test_fit_recovers_a_consistent_rod",
        "test_batches_and_sweeps_of_consistent_rods",
        "test_seed_is_the_constant_density_case",
        "test_scene_file_and_modes_command",
        # [density_and_rotary_inertia] stays in CI
        "test_fitting_nondimensionalisation_is_exact_for_the_consistent_model[material_density]",
    ),
    "test_derived": ("test_the_prefix_squarings_of_each_scene_are_its_own",),
    "test_docs": (  # each page's blocks run fits and sweeps at full size
        "test_examples[docs/how-to/sweeps.md]",
        "test_examples[docs/how-to/fitting.md]",
        "test_examples[README.md]",
        "test_examples[docs/how-to/natural-frequencies.md]",
        "test_examples[docs/how-to/command-line.md]",
    ),
    "test_expm": ("test_second_derivatives_in_every_order_agree_with_differences",),
    "test_fit_batch": (
        "test_batch_fit_recovers_each_target_and_reports_a_broken_one",
        # four fits' compilations (two alone, two batches): about 8 minutes on two cores
        "test_both_schedules_are_each_target_alone",
    ),
    "test_fit_medium": (
        "test_a_batch_in_a_medium_is_each_target_alone",
        # the same recovery, at the same size and seed, is asserted by notebooks/viscous_filament.py
        # (section 4), which CI runs
        "test_stiffness_of_a_hinged_heave_filament_is_recovered",
    ),
    "test_fitting": (
        "test_synthetic_recovery_from_centerlines",
        "test_tip_only_recovery_where_identifiable",
        "test_interrupted_anywhere_resumes_to_the_uninterrupted_fit",
        "test_very_stiff_rod_is_flagged",
    ),
    "test_gradients": ("test_gradients[prefix-fwd-radius]",),  # prefix-rev stays in CI
    "test_hostile_paths": (
        "test_a_fit_keeps_a_result_of_other_inputs",  # the same check of a sweep and modes in CI
        "test_a_batch_resumed_in_another_order_resumes_each_target_from_its_own_state",
        "test_a_batch_fit_keeps_a_batch_of_other_inputs",
        "test_a_batch_members_seconds_add_up_to_its_phases",
    ),
    "test_medium_models": (  # [heave-free] stays in CI
        "test_seed_is_the_consistent_model_at_constant_density[hinged-heave-free]",
        "test_seed_is_the_consistent_model_at_constant_density[pitch-pinned]",
    ),
    "test_modes_cli": ("test_modes_command_end_to_end",),
    "test_pair_up": (
        "test_a_sweep_block_is_the_same_paired_or_not",
        "test_a_paired_batch_simulates_each_member_as_alone",
    ),
    "test_scenes": (  # the prefix scheme's documented validity of the five heaviest presets
        "test_documented_validity[fig5.2b-prefix]",
        "test_documented_validity[fig4.1a-prefix]",
        "test_documented_validity[fig5.2a-prefix]",
        "test_documented_validity[fig5.3b-prefix]",
        "test_documented_validity[fig4.1b-prefix]",
    ),
    "test_solver": ("test_an_exhausted_interpolant_budget_falls_back_or_is_reported",),
    "test_spectral": (
        "test_auto_chooses_and_says_so",
        "test_spectral_equals_direct",
        "test_bessel_series_and_sampling_agree",
    ),
    "test_sweep": (
        "test_every_cell_equals_a_direct_simulation",
        "test_two_processes_on_localhost_write_the_store_of_one",
        "test_the_rule_is_the_fewest_panels_resolving_every_probe",
        "test_interrupted_sweep_resumes_to_the_same_store",  # tests/test_hostile_sweep.py resumes
    ),
    "test_superposition": ("test_two_modes_superpose[prefix]",),  # [continuous] stays in CI
}


def pytest_sessionfinish(session, exitstatus):
    """The controller (or a run without workers) removes the run's compilation cache."""
    if _OWN_CACHE:
        import shutil

        shutil.rmtree(os.environ[_CACHE_ENV], ignore_errors=True)


def pytest_addoption(parser):
    parser.addoption(
        "--full",
        action="store_true",
        help="run the full suite: also the tests of tests/conftest.py's FULL, which CI leaves out",
    )


def _listed(table, item) -> bool:
    module = item.module.__name__.rpartition(".")[2]
    listed = table.get(module, ())
    return getattr(item, "originalname", item.name) in listed or item.name in listed


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark the tests of `SLOW` and `FULL` slow (before `-m` deselects), skip those of `FULL`
    without `--full`, then group and order them."""
    full = config.getoption("--full")
    for item in items:
        in_full = _listed(FULL, item)
        if in_full or _listed(SLOW, item):
            item.add_marker(pytest.mark.slow)
        if in_full and not full:
            item.add_marker(pytest.mark.skip(reason="full tier: python -m pytest --full"))
    _group_and_order(items)


#: Rough seconds per xdist group on a 2-core machine (from `pytest --durations`), heaviest first:
#: with `--no-loadscope-reorder` (pyproject's addopts) groups are handed to the workers in
#: collection order, so the long ones start first and the two workers finish together
#: (longest-processing-time-first). Unlisted groups count as short.
GROUP_SECONDS = {
    "test_fitting": 230,
    "test_consistent": 145,
    "test_sweep": 170,
    "test_fit_batch": 150,
    "test_fit_medium": 150,
    "test_spectral": 110,
    "test_fitting_tip": 100,
    "test_gradients": 100,
    "test_batch": 100,
    "test_compile_cache": 40,
    "test_docs": 80,
    "test_stress": 55,
    "test_sweep_two": 50,
    "test_quadrature": 50,
    "test_vmap": 50,
    "test_fuzz": 45,
    "test_expm": 45,
    "test_fitting_stiff": 43,
    "test_modes": 40,
    "test_cli": 40,
    "test_superposition": 35,
    "test_solver": 35,
}


def _group(item) -> str:
    return next(m.args[0] for m in item.iter_markers() if m.name == "xdist_group")


def _group_and_order(items):
    """Under pytest-xdist (`--dist loadgroup`), each test module runs in one worker (its module
    fixtures computed once), unless a test names another module's group to share its fixtures;
    the heaviest groups come first (`GROUP_SECONDS`), each group's tests in their own order."""
    for item in items:
        if not any(m.name == "xdist_group" for m in item.iter_markers()):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
    order = {id(item): i for i, item in enumerate(items)}
    first = {}
    for item in items:
        first.setdefault(_group(item), order[id(item)])
    # within a group, the group's own module first: a guest test (the fit report's browser test)
    # then reuses the module's results before the module switch releases the compiled programs
    items.sort(
        key=lambda it: (
            -GROUP_SECONDS.get(_group(it), 0),
            first[_group(it)],
            it.module.__name__ != _group(it),
            order[id(it)],
        )
    )
