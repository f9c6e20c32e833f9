"""``radarnav monitor``: the live operator page (docs/monitor.md).

A small aiohttp server subscribes to every vehicle's planner state on Zenoh
(``radarnav/<vehicle_id>/planner/state``, docs/planner-state-format.md; the step loop of docs/model.md
E.7 publishes it) or plays a finished run directory back, keeps the latest state of each vehicle and a
short history, and pushes every state to the page over a WebSocket. The page (``static/``: plain
JavaScript and canvas, no build step, no CDN) draws the belief map (B.2), the trajectory, the per-move
Q values (E.2), the entropy and P_D curves (D.1), the detector (C.1) and the link health.
"""
