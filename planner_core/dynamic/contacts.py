"""The contact and impulse models of a node.

A ContactModel6D at the sole centre of each foot in contact (the layout's sole frame, so friction and
centre of pressure are taken about the sole) and a ContactModel3D at each hand in contact; both in
LOCAL_WORLD_ALIGNED, so contact forces are world-axes forces on the robot, with Baumgarte gains
towards the planned placement (a sole flat at its Bézier target, a hand's contact patch on the
surface it holds, NodeContext.contact_point) so that the
discretised contacts do not drift. Where a contact is made, an impulse node joins every contact of
the next segment (the landing velocity goes to zero there).
"""

from __future__ import annotations

import crocoddyl
import numpy as np
import pinocchio as pin

from ..frames import FEET
from .costs import NodeContext


def contact_models(ctx: NodeContext) -> crocoddyl.ContactModelMultiple:
    layout = ctx.layout
    contacts = crocoddyl.ContactModelMultiple(layout.state, layout.nu)
    gains = np.array([layout.options.contacts.stiffness, layout.options.contacts.damping])
    for frame in ctx.node.contacts:
        fid = layout.contact_ids[frame]
        if frame in FEET:
            model = crocoddyl.ContactModel6D(layout.state, fid, ctx.sole_placement(frame), pin.LOCAL_WORLD_ALIGNED, layout.nu, gains)
        else:
            model = crocoddyl.ContactModel3D(layout.state, fid, ctx.contact_point(frame), pin.LOCAL_WORLD_ALIGNED, layout.nu, gains)
        contacts.addContact(f"contact_{frame}", model)
    return contacts


def impulse_models(ctx: NodeContext) -> crocoddyl.ImpulseModelMultiple:
    layout = ctx.layout
    impulses = crocoddyl.ImpulseModelMultiple(layout.state)
    for frame in ctx.node.contacts:
        fid = layout.contact_ids[frame]
        model = (crocoddyl.ImpulseModel6D(layout.state, fid, pin.LOCAL_WORLD_ALIGNED) if frame in FEET
                 else crocoddyl.ImpulseModel3D(layout.state, fid, pin.LOCAL_WORLD_ALIGNED))
        impulses.addImpulse(f"impulse_{frame}", model)
    return impulses
