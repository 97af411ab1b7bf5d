"""Default ECN training method, chosen on the development data (docs/validation.md).

On the adult development sets (Winter's three cadences, OpenSim subject01 planar and 3-D) the
simulation-trained level network transferred only when it was kept from fitting details of
the simulation that real walking does not share: a ridge map of the simulated data transfers
at a strong penalty and not at a weak one (``scripts/sim_ridge_transfer.py``), and a real
adult's hip angle lies up to 20-25 deg below the simulated human's (more extension, less
flexion). Varied gaits (gait styles) make the simulated kinematics-to-moment map one that
transfers at the knee too (the same diagnostic with styles), and strong input noise keeps the
network close to it. These four settings, measured one by one and together over seeds 0-2,
are the defaults of :class:`~exo_sim.core.ecn.training.TrainEcnConfig` and of ``exo-sim
train-ecn``: input noise, hip offset, target low-pass and gait styles.
"""

from exo_sim.core.sim.reference import GaitStyleRanges, STYLE_RANGES

#: Gaussian noise on the standardized kinematic inputs of every minibatch, in feature standard
#: deviations (for a linear map, input noise of variance s^2 acts as a ridge penalty of about
#: N s^2 on N samples). With gait styles 2.0 (the largest allowed) and 1.5 gave the same mean
#: over seeds 0-2 and 1.0 far less (docs/validation.md, "Gait styles").
INPUT_NOISE = 2.0
#: Offset drawn per episode and added to the sensed hip angles (both legs), rad: covers the
#: real adults' lower hip angles.
HIP_OFFSET_RANGE_RAD = (-0.4, 0.0)
#: Zero-phase low-pass cutoff of the biological moment targets, Hz (drops the simulated
#: contact transients above it).
TARGET_LOWPASS_HZ = 6.0

#: Whether ``exo-sim train-ecn`` draws a gait style per episode by default (``--gait-styles`` /
#: ``--no-gait-styles``): the simulated human follows a varied reference
#: (:data:`~exo_sim.core.sim.reference.STYLE_RANGES`), so the training kinematics, and the
#: moments the physics gives for them, cover more than one normative gait.
GAIT_STYLES = True


def style_ranges(gait_styles: bool) -> GaitStyleRanges | None:
    """Return the gait style ranges of a run with gait styles on or off (None when off)."""
    return STYLE_RANGES if gait_styles else None


def default_style_ranges() -> GaitStyleRanges | None:
    """Return the gait style ranges of a default training run (:data:`GAIT_STYLES`)."""
    return style_ranges(GAIT_STYLES)


#: Seeds distilled into the shipped network, per terrain (``exo-sim train-ecn-all``; other
#: terrains get ``exo-sim train-ecn``'s default of 3). The level network is the one checked on
#: real walking, where the knee depends on the seed (three-seed ensembles 0.58 / 0.72 / 0.70 on
#: the development sets): nine seeds average that out.
ENSEMBLE_BY_TERRAIN = {'level': 9}

#: Human policy of each terrain's shipped ECN (``exo-sim train-ecn-all``; other terrains: the
#: committed ``models/human_policy``). The level network is trained with the reward-version-8
#: fine-tune, which lands heel-first on level ground: its knee moments are the closest to the
#: adult tables, and the level ECN trained with it transfers best (docs/validation.md, "Reward
#: version 8"). It walks every level walk of the table but falls on some slopes, so the slope
#: networks keep the committed human.
POLICY_BY_TERRAIN = {'level': 'models/human_policy_pool/hcn_v8_21735232'}
