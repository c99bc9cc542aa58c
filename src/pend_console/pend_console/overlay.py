"""The model overlay's loop, without ROS: every ``period`` s the newest ``span`` s of samples go to
:func:`pend_console.prediction.live_prediction` in a worker process (its CPU and the GIL stay away
from the node's threads) and the result to every page."""
import asyncio


async def overlay_loop(state, web, pool, period, span):
    """Run on the web server's loop (``web.submit(overlay_loop(...))``)."""
    loop = asyncio.get_running_loop()
    weights = {}
    while True:
        await asyncio.sleep(period)
        with state.lock:
            model = state.overlay['model']
            arrays = state.samples.run_arrays(span) if model else None
        if not arrays:
            continue
        t, u, x, th, t0 = arrays
        try:
            pred = await loop.run_in_executor(pool, _predict, t, u, x, th, model, t0, weights.get(model))
        except Exception as err:
            with state.lock:
                state.overlay['message'] = f'prediction failed: {err}'
            continue
        weights[model] = pred.pop('weights')
        with state.lock:
            if state.overlay['model'] != model:
                continue
            state.overlay.update(fit_pct=pred['fit_pct'], message=(
                f'{pred["horizon_s"]:g} s prediction on the last {t[-1] - t[0]:.1f} s'))
        web.publish_prediction(pred)


def _predict(t, u, x, th, model, t0, weights):
    from .prediction import live_prediction      # in the worker process
    return live_prediction(t, u, x, th, model, t0=t0, weights=weights)


__all__ = ['overlay_loop']
