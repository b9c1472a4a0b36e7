"""One router per resource; :data:`api_router` mounts them all under ``/api/v1``."""

from fastapi import APIRouter, Depends

from app.api.problems import problem_responses
from app.api.request_check import check_request
from app.api.routes import (
    audit,
    auth,
    calibration_runs,
    calibrations,
    device_control,
    devices,
    emg,
    health,
    limits,
    linkage,
    live,
    measurements,
    patients,
    prescriptions,
    reports,
    sessions,
    templates,
    trends,
    users,
)

PROTECTED = problem_responses(400, 401, 403, 404, 409, 413, 422, 503)

# Every route first refuses NUL, invalid Unicode and NaN / Infinity (app/api/request_check.py).
api_router = APIRouter(prefix="/api/v1", dependencies=[Depends(check_request)])
api_router.include_router(health.router)
api_router.include_router(auth.router, responses=problem_responses(400, 401, 413, 422, 503))
for module in (
    users,
    devices,
    device_control,
    patients,
    measurements,
    calibrations,
    calibration_runs,
    limits,
    emg,
    templates,
    prescriptions,
    sessions,
    live,
    trends,
    audit,
    linkage,
    reports,
):
    api_router.include_router(module.router, responses=PROTECTED)
