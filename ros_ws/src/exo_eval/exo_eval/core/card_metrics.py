"""Store evaluation results in the ECN model cards.

``metrics.reference_gait``: the rows of an ``exo-eval evaluate`` on the Schwartz sample bags (the
reference-gait check, in distribution; every torque delay: zero-lag and peak cross-correlation,
mean powers); ``metrics.transfer``: the zero-delay trials of an ``exo-eval transfer`` (real adult
development data, with the baselines); ``metrics.delay_input``: a delay-input study
(:mod:`exo_eval.core.delay_input`) of the model. The card is rewritten with its weights unchanged.

Each result document records the sha256 digest of the weights it was computed with; results
whose digest differs from the card's (a model retrained after the evaluation) are refused, so a
card never shows another model's figures.
"""

from __future__ import annotations

from pathlib import Path

from exo_eval.core.errors import InputFileError

#: Commands recorded in the cards beside the results they produced.
EVALUATE_COMMAND = 'exo-eval evaluate --bags data/samples --models models --out out/ecn_eval'
TRANSFER_COMMAND = 'exo-eval transfer --data ../shared/data --models models --out out/transfer'
DELAY_INPUT_COMMAND = 'exo-eval delay-input'

_ROW_KEYS = ('condition', 'model_role', 'delay_s', 'subjects', 'xcorr', 'xcorr_peak', 'power')


def check_weights(source: str | Path, recorded: dict, name: str, weights_sha256: str) -> None:
    """Raise unless a result document's digest of model ``name`` equals the card's.

    :param source: the document's path, for the message.
    :param recorded: ``{model name: weights sha256}`` the document records.
    :raises InputFileError: the document has no digest for ``name`` (written before digests
        were recorded) or another one (the model changed since it was computed).
    """
    found = recorded.get(name)
    if found is None:
        raise InputFileError(source, f'records no weights digest for {name}; run the command '
                             'that wrote it again', column='weights_sha256')
    if found != weights_sha256:
        raise InputFileError(source, f'was computed with other weights than models/{name} '
                             'holds now (retrained since?); run the command that wrote it '
                             'again', column='weights_sha256', expected=weights_sha256,
                             found=found)


def document_digests(document: dict) -> dict[str, str | None]:
    """Return ``{model name: weights sha256}`` of an evaluate / transfer metrics.json."""
    return {k: v.get('weights_sha256') for k, v in document.get('models', {}).items()}


def card_metrics(card_metrics_in: dict, name: str, evaluation: dict, transfer: dict | None,
                 delay: dict | None, command: str = EVALUATE_COMMAND, *,
                 weights_sha256: str | None = None,
                 sources: tuple[str, str, str] = ('metrics.json', 'transfer metrics.json',
                                                  'delay_input.json')) -> dict:
    """Return the card's ``metrics`` with the results of model ``name`` stored.

    :param card_metrics_in: the card's current ``metrics`` (not modified).
    :param evaluation: metrics.json of ``exo-eval evaluate``; its ``table`` rows of ``name``.
    :param transfer: metrics.json of ``exo-eval transfer``, or None.
    :param delay: delay_input.json, stored when its model folder is named ``name``; or None.
    :param weights_sha256: the card's weights digest; when given, every document used must
        record the same one for ``name`` (:func:`check_weights`).
    :param sources: the paths of evaluation, transfer and delay, for error messages.
    :raises InputFileError: a document's results belong to other weights.
    """
    use_transfer = transfer is not None and any(t['model'] == name for t in transfer['trials'])
    use_delay = delay is not None and Path(delay['model']).name == name
    if weights_sha256 is not None:
        check_weights(sources[0], document_digests(evaluation), name, weights_sha256)
        if use_transfer:
            check_weights(sources[1], document_digests(transfer), name, weights_sha256)
        if use_delay:
            check_weights(sources[2], {name: delay.get('weights_sha256')}, name, weights_sha256)
    metrics = dict(card_metrics_in)
    metrics.pop('real_data', None)
    metrics['reference_gait'] = {
        'command': command, 'settings': evaluation['settings'],
        'rows': [{k: r[k] for k in _ROW_KEYS} for r in evaluation['table'] if r['model'] == name]}
    if use_transfer:
        metrics['transfer'] = {
            'command': TRANSFER_COMMAND,
            'trials': [{k: t[k] for k in ('subject', 'condition', 'model', 'xcorr')}
                       for t in transfer['trials'] if t['delay_s'] == 0]}
    if use_delay:
        metrics['delay_input'] = {
            'command': f"{DELAY_INPUT_COMMAND} --model {delay['model']} --bag {delay['bag']}",
            **delay}
    return metrics


def rewrite_card_metrics(folder: str | Path, metrics: dict) -> Path:
    """Save the model in ``folder`` again with ``metrics`` as its card's metrics block.

    :raises ModelError: the folder is not a valid model (exo_controller.core.model_io).
    """
    from exo_controller.core.model_io import load_model, save_model
    m = load_model(folder)
    return save_model(folder, m.network, name=m.card['name'], terrain=m.card['terrain'],
                      training=m.card['training'], metrics=metrics,
                      max_torque_nm=m.card['max_torque_nm'],
                      default_delay_s=m.card['default_delay_s'],
                      description=m.card.get('description', ''))
