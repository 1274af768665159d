// The World's physics-step loop inside PyBullet's tick (see cinema_env/sim/tick_plugin.py).
//
// PyBullet calls preTickPluginCallback / postTickPluginCallback around every physics step of
// the client that loaded the plugin. Per physics step, exactly as World.step does in Python:
// pre-tick: each actor's kinematic pose, the inner loops (the CasADi-generated function
// INNER_LOOP, compiled into this library), each drone's force and torque at its centre of mass
// (world frame); post-tick: each drone's pose and velocity into the inner loops' measurement
// buffer, and every contact point (the query is skipped in a physics step in which every
// drone was clear of everything, see drones_clear: no contact point can exist then). Python
// owns every buffer and makes one call per control step, cinema_tick_run, which does what
// World.step does around the physics steps (clip the inputs, latch the commands, advance the
// gimbals, set the actors' base velocities, move them along a line) and submits the physics
// steps through the plugin's own client handle (the same commands pybullet's resetBaseVelocity
// and stepSimulation submit), then fills the drones' model-layout states.
//
// One library serves every client of the process while PyBullet ticks it per client, so the
// state lives in slots: Python picks a free slot (cinema_tick_claim), names it for the next
// load (cinema_tick_bind_next_load), then loads the plugin, whose initPlugin stores the slot in
// context->m_userPointer. Libraries built for other team sizes are loaded into the same
// process: everything but the exported API is hidden and the library binds its own symbols
// (-fvisibility=hidden, -Bsymbolic), or one library's code would use another's globals.
// Python owns every buffer; the tables that index them (sizes N_*, config C_*, buffer
// addresses B_*, limits L_*, clearance R_*) come from tick_plugin.py, which writes them into
// tick_plugin_tables.h.
//
// The declarations below restate the few parts of PyBullet's C API (examples/SharedMemory/
// PhysicsClientC_API.h and SharedMemoryPublic.h of pybullet 3.2.7) that are used; pybullet's
// extension module exports these functions and the library links against it.

#include <cmath>
#include <cstdint>
#include <cstring>

#include "tick_plugin_tables.h"

extern "C" {
#include INNER_LOOP_SOURCE
}

extern "C" {
typedef struct b3PhysicsClientHandle__* b3PhysicsClientHandle;
typedef struct b3SharedMemoryCommandHandle__* b3SharedMemoryCommandHandle;
typedef struct b3SharedMemoryStatusHandle__* b3SharedMemoryStatusHandle;

struct b3ContactPointData {
    int m_contactFlags;
    int m_bodyUniqueIdA;
    int m_bodyUniqueIdB;
    int m_linkIndexA;
    int m_linkIndexB;
    double m_positionOnAInWS[3];
    double m_positionOnBInWS[3];
    double m_contactNormalOnBInWS[3];
    double m_contactDistance;
    double m_normalForce;
    double m_linearFrictionForce1;
    double m_linearFrictionForce2;
    double m_linearFrictionDirection1[3];
    double m_linearFrictionDirection2[3];
};

struct b3ContactInformation {
    int m_numContactPoints;
    struct b3ContactPointData* m_contactPointData;
};

struct b3PluginContext {  // leading members only: PyBullet allocates it
    b3PhysicsClientHandle m_physClient;
    void* m_userPointer;
};

int b3SubmitClientCommand(b3PhysicsClientHandle, b3SharedMemoryCommandHandle);
b3SharedMemoryStatusHandle b3ProcessServerStatus(b3PhysicsClientHandle);
int b3GetStatusActualState(b3SharedMemoryStatusHandle, int*, int*, int*, const double**,
                           const double**, const double**, const double**);
b3SharedMemoryCommandHandle b3RequestActualStateCommandInit(b3PhysicsClientHandle, int);
b3SharedMemoryCommandHandle b3ApplyExternalForceCommandInit(b3PhysicsClientHandle);
void b3ApplyExternalForce(b3SharedMemoryCommandHandle, int, int, const double*, const double*,
                          int);
void b3ApplyExternalTorque(b3SharedMemoryCommandHandle, int, int, const double*, int);
b3SharedMemoryCommandHandle b3CreatePoseCommandInit(b3PhysicsClientHandle, int);
int b3CreatePoseCommandSetBasePosition(b3SharedMemoryCommandHandle, double, double, double);
int b3CreatePoseCommandSetBaseOrientation(b3SharedMemoryCommandHandle, double, double, double,
                                          double);
int b3CreatePoseCommandSetBaseLinearVelocity(b3SharedMemoryCommandHandle, const double*);
int b3CreatePoseCommandSetBaseAngularVelocity(b3SharedMemoryCommandHandle, const double*);
b3SharedMemoryCommandHandle b3InitStepSimulationCommand(b3PhysicsClientHandle);
b3SharedMemoryCommandHandle b3InitRequestContactPointInformation(b3PhysicsClientHandle);
void b3GetContactPointInformation(b3PhysicsClientHandle, struct b3ContactInformation*);
}

namespace {

const int kMagicNumber = 202010061;  // SHARED_MEMORY_MAGIC_NUMBER of pybullet 3.2.7
const int kMaxSlots = 64;

struct Slot {
    int in_use;
    b3PhysicsClientHandle client;  // the plugin's handle on the client that loaded it
    int64_t* config;               // C_*
    double* const* b;              // B_*
    const int64_t* ids;            // the drones' body ids, then the actors'
    int64_t* contacts;             // N_MAX_CONTACTS x 3: physics step, body A, body B
    int current;  // the loop state is read from B_STATE0 + current, written to the other
    double actor_now[3 * N_MAX_BODIES];  // K x 3, actor centres in the current physics step
    int running;   // inside cinema_tick_run: the callbacks act
    int substeps;  // physics steps of the current control step
    int substep;
    int n_contacts;
    int n_dropped;  // contact points beyond N_MAX_CONTACTS in this control step
};

Slot g_slots[kMaxSlots];
casadi_int g_iw[1024];
double g_w[65536];

// numpy's maximum and minimum (NaN propagates).
double np_max(double x, double bound) { return x != x || x >= bound ? x : bound; }
double np_min(double x, double bound) { return x != x || x <= bound ? x : bound; }

// pybullet's getEulerFromQuaternion (examples/pybullet/pybullet.c of 3.2.7): the same
// operations, so that the same doubles come out. quat is x, y, z, w; rpy roll, pitch, yaw.
void euler_from_quaternion(const double* quat, double* rpy) {
    const double pi = 3.1415926535897932384626433832795029;
    double sqx = quat[0] * quat[0];
    double sqy = quat[1] * quat[1];
    double sqz = quat[2] * quat[2];
    double squ = quat[3] * quat[3];
    double sarg = -2 * (quat[0] * quat[2] - quat[3] * quat[1]);
    if (sarg <= -0.99999) {
        rpy[0] = 0;
        rpy[1] = -0.5 * pi;
        rpy[2] = 2 * std::atan2(quat[0], -quat[1]);
    } else if (sarg >= 0.99999) {
        rpy[0] = 0;
        rpy[1] = 0.5 * pi;
        rpy[2] = 2 * std::atan2(-quat[0], quat[1]);
    } else {
        rpy[0] = std::atan2(2 * (quat[1] * quat[2] + quat[3] * quat[0]), squ - sqx - sqy + sqz);
        rpy[1] = std::asin(sarg);
        rpy[2] = std::atan2(2 * (quat[0] * quat[1] + quat[3] * quat[2]), squ + sqx - sqy - sqz);
    }
}

// A command submitted and its status taken. The plugin's client is the PhysicsDirect PyBullet
// makes for its plugins, which runs a command when it is submitted, so the status is there at
// once: this is b3SubmitClientCommandAndWaitStatus without its wait loop, whose timeout clock
// (a heap-allocated b3Clock and three gettimeofday calls) and profile zones cost more than a
// force or a state read itself.
b3SharedMemoryStatusHandle submit(b3PhysicsClientHandle client,
                                  b3SharedMemoryCommandHandle command) {
    b3SubmitClientCommand(client, command);
    return b3ProcessServerStatus(client);
}

// Squared distance (m^2) from point p to the axis-aligned box (min xyz, max xyz) `box` moved
// by `offset` (nullptr: not moved); 0 inside it.
double box_distance_squared(const double* p, const double* box, const double* offset) {
    double sum = 0.0;
    for (int c = 0; c < 3; ++c) {
        double shift = offset != nullptr ? offset[c] : 0.0;
        double below = box[c] + shift - p[c];
        double above = p[c] - box[3 + c] - shift;
        double gap = below > above ? below : above;
        if (gap > 0.0) sum += gap * gap;
    }
    return sum;
}

// Whether every drone, over the physics step that moved it from `before` to `after` (M x 3,
// m, world), stayed farther than its reach from the ground, every obstacle, every actor (at
// its pose in this step) and every other drone. A drone's reach is its bounding radius plus
// the distance it moved plus the clearance margin, which is larger than Bullet's contact
// breaking threshold and collision margins: Bullet keeps contact points only for shapes
// closer than those, so then the step has no contact point that involves a drone and the
// contact query can be skipped (pairs without a drone are filtered out of the collisions).
bool drones_clear(const Slot& s, const double* before, const double* after) {
    if (!s.config[C_CLEARANCE]) return false;
    const double* clearance = s.b[B_CLEARANCE];
    int n_drones = static_cast<int>(s.config[C_DRONES]);
    double reach[N_MAX_BODIES];
    for (int j = 0; j < n_drones; ++j) {
        double moved = 0.0;
        for (int c = 0; c < 3; ++c) {
            double d = after[3 * j + c] - before[3 * j + c];
            moved += d * d;
        }
        // (NaN fails every comparison below, so it counts as not clear.)
        reach[j] = clearance[R_DRONE_RADIUS] + std::sqrt(moved) + clearance[R_MARGIN];
    }
    for (int j = 0; j < n_drones; ++j) {
        const double* p = after + 3 * j;
        double r2 = reach[j] * reach[j];
        if (!(p[2] - reach[j] > clearance[R_GROUND_Z])) return false;
        for (int o = 0; o < s.config[C_OBSTACLES]; ++o) {
            if (!(box_distance_squared(p, s.b[B_OBSTACLE_BOXES] + 6 * o, nullptr) > r2)) {
                return false;
            }
        }
        for (int k = 0; k < s.config[C_ACTORS]; ++k) {
            if (!(box_distance_squared(p, s.b[B_ACTOR_BOXES] + 6 * k, s.actor_now + 3 * k) >
                  r2)) {
                return false;
            }
        }
        for (int i = j + 1; i < n_drones; ++i) {
            double d2 = 0.0;
            for (int c = 0; c < 3; ++c) {
                double d = p[c] - after[3 * i + c];
                d2 += d * d;
            }
            double both = reach[j] + reach[i];
            if (!(d2 > both * both)) return false;
        }
    }
    return true;
}

Slot* slot_of(struct b3PluginContext* context) {
    long index = reinterpret_cast<long>(context->m_userPointer) - 1;
    if (index < 0 || index >= kMaxSlots || !g_slots[index].in_use) return nullptr;
    return &g_slots[index];
}

int g_slot_to_bind = -1;

}  // namespace

#define EXPORT __attribute__((visibility("default")))

extern "C" {

EXPORT void cinema_tick_bind_next_load(int slot) { g_slot_to_bind = slot; }

EXPORT int cinema_tick_claim() {
    for (int i = 0; i < kMaxSlots; ++i) {
        if (!g_slots[i].in_use) {
            std::memset(&g_slots[i], 0, sizeof(Slot));
            g_slots[i].in_use = 1;
            return i;
        }
    }
    return -1;
}

EXPORT void cinema_tick_release(int slot) {
    if (slot >= 0 && slot < kMaxSlots) g_slots[slot].in_use = 0;
}

// Point a slot at Python's tables (kept alive and in place while bound): the config C_*, the
// buffer addresses B_*, the body ids (drones, then actors) and the contact table.
EXPORT int cinema_tick_bind(int slot, int64_t* config, double* const* buffers,
                            const int64_t* ids, int64_t* contacts) {
    if (slot < 0 || slot >= kMaxSlots || config[C_DRONES] > N_MAX_BODIES ||
        config[C_ACTORS] > N_MAX_BODIES) {
        return 0;
    }
    Slot& s = g_slots[slot];
    s.config = config;
    s.b = buffers;
    s.ids = ids;
    s.contacts = contacts;
    s.running = 0;
    return 1;
}

// One control step, as World.step, from the bound inputs: the physical inputs (M x 6) clipped
// to +-u_max, the inner loops' commands latched, the gimbals advanced at their clipped rates
// for the control step and clipped to their range, each actor's base velocity (K x 3, m/s,
// world; zero angular velocity) set, then `substeps` physics steps with the actors moved
// linearly from actor_start to actor_end (K x 3, m, world; actor_start becomes actor_end) and
// the loop state in state array `current`. Writes the state array now holding the loop state
// and the number of contact points that did not fit; fills every drone's model-layout state
// (its Euler angles as pybullet's getEulerFromQuaternion gives them) and velocity; returns the
// contact points recorded (in the contact table and B_CONTACT_POSITIONS).
EXPORT int cinema_tick_run(int slot, int substeps, int current, int* now_current, int* dropped) {
    Slot& s = g_slots[slot];
    double* const* b = s.b;
    const double* limits = b[B_LIMITS];
    int n_drones = static_cast<int>(s.config[C_DRONES]);
    int n_actors = static_cast<int>(s.config[C_ACTORS]);
    b3PhysicsClientHandle client = s.client;
    double duration = substeps * limits[L_DT];
    for (int j = 0; j < n_drones; ++j) {
        double u[N_INPUT];
        for (int c = 0; c < N_INPUT; ++c) {
            double bound = limits[L_U_MAX + c];
            u[c] = np_min(np_max(b[B_INPUTS][N_INPUT * j + c], -bound), bound);
        }
        std::memcpy(b[B_COMMANDS] + N_COMMAND * j, u, N_COMMAND * sizeof(double));
        for (int a = 0; a < 2; ++a) {
            double limit = limits[L_GIMBAL_RATE];
            double rate = np_min(np_max(u[N_COMMAND + a], -limit), limit);
            double* angle = b[B_GIMBALS] + 2 * j + a;
            *angle = np_min(np_max(*angle + rate * duration, limits[L_GIMBAL_LOW + a]),
                            limits[L_GIMBAL_HIGH + a]);
        }
    }
    const double zero[3] = {0.0, 0.0, 0.0};
    for (int k = 0; k < n_actors; ++k) {
        b3SharedMemoryCommandHandle velocity =
            b3CreatePoseCommandInit(client, static_cast<int>(s.ids[n_drones + k]));
        b3CreatePoseCommandSetBaseLinearVelocity(velocity, b[B_ACTOR_VELOCITIES] + 3 * k);
        b3CreatePoseCommandSetBaseAngularVelocity(velocity, zero);
        submit(client, velocity);
    }
    s.running = 1;
    s.substeps = substeps;
    s.substep = 0;
    s.current = current;
    s.n_contacts = 0;
    s.n_dropped = 0;
    for (int i = 0; i < substeps; ++i) {
        submit(client, b3InitStepSimulationCommand(client));
    }
    s.running = 0;
    std::memcpy(b[B_ACTOR_START], b[B_ACTOR_END], 3 * n_actors * sizeof(double));
    for (int j = 0; j < n_drones; ++j) {
        const double* row = b[B_MEASUREMENTS] + N_MEASUREMENT * j;
        double* x = b[B_MODEL_STATES] + N_STATE * j;
        std::memcpy(x, b[B_POSITIONS] + 3 * j, 3 * sizeof(double));
        x[3] = row[4];
        x[4] = row[5];
        euler_from_quaternion(row, x + 5);
        std::memcpy(x + 8, b[B_GIMBALS] + 2 * j, 2 * sizeof(double));
        std::memcpy(b[B_VELOCITIES] + 3 * j, row + 4, 3 * sizeof(double));
    }
    *now_current = s.current;
    *dropped = s.n_dropped;
    return s.n_contacts;
}

EXPORT int initPlugin_cinema_tick(struct b3PluginContext* context) {
    context->m_userPointer = reinterpret_cast<void*>(static_cast<long>(g_slot_to_bind + 1));
    if (g_slot_to_bind >= 0 && g_slot_to_bind < kMaxSlots) {
        g_slots[g_slot_to_bind].client = context->m_physClient;
    }
    g_slot_to_bind = -1;
    return kMagicNumber;
}

EXPORT void exitPlugin_cinema_tick(struct b3PluginContext* context) {
    context->m_userPointer = nullptr;
}

EXPORT int executePluginCommand_cinema_tick(struct b3PluginContext*, const void*) { return 0; }

EXPORT int preTickPluginCallback_cinema_tick(struct b3PluginContext* context) {
    Slot* s = slot_of(context);
    if (s == nullptr || !s->running) return 0;
    b3PhysicsClientHandle client = context->m_physClient;
    double* const* b = s->b;
    int n_drones = static_cast<int>(s->config[C_DRONES]);
    // The fraction of the control step done at the end of this physics step, as numpy's
    // arange(1, substeps + 1) / substeps.
    double fraction = static_cast<double>(s->substep + 1) / static_cast<double>(s->substeps);
    for (int k = 0; k < s->config[C_ACTORS]; ++k) {
        const double* start = b[B_ACTOR_START] + 3 * k;
        const double* end = b[B_ACTOR_END] + 3 * k;
        double* p = s->actor_now + 3 * k;
        for (int c = 0; c < 3; ++c) p[c] = start[c] + fraction * (end[c] - start[c]);
        b3SharedMemoryCommandHandle pose =
            b3CreatePoseCommandInit(client, static_cast<int>(s->ids[n_drones + k]));
        b3CreatePoseCommandSetBasePosition(pose, p[0], p[1], p[2]);
        b3CreatePoseCommandSetBaseOrientation(pose, 0.0, 0.0, 0.0, 1.0);
        submit(client, pose);
    }
    const double* arg[3] = {b[B_MEASUREMENTS], b[B_COMMANDS], b[B_STATE0 + s->current]};
    double* res[2] = {b[B_WRENCHES], b[B_STATE0 + 1 - s->current]};
    INNER_LOOP(arg, res, g_iw, g_w, 0);
    s->current = 1 - s->current;
    for (int j = 0; j < n_drones; ++j) {
        // One command per force and per torque: b3ApplyExternalForce/Torque index their
        // vectors with index + i, not 3 index + i, so a second entry would overwrite the first.
        const double* wrench = b[B_WRENCHES] + N_WRENCH * j;
        int body = static_cast<int>(s->ids[j]);
        b3SharedMemoryCommandHandle force = b3ApplyExternalForceCommandInit(client);
        b3ApplyExternalForce(force, body, -1, wrench, b[B_POSITIONS] + 3 * j, N_WORLD_FRAME);
        submit(client, force);
        b3SharedMemoryCommandHandle torque = b3ApplyExternalForceCommandInit(client);
        b3ApplyExternalTorque(torque, body, -1, wrench + 3, N_WORLD_FRAME);
        submit(client, torque);
    }
    return 0;
}

EXPORT int postTickPluginCallback_cinema_tick(struct b3PluginContext* context) {
    Slot* s = slot_of(context);
    if (s == nullptr || !s->running) return 0;
    b3PhysicsClientHandle client = context->m_physClient;
    double* const* b = s->b;
    double* positions = b[B_POSITIONS];
    int n_drones = static_cast<int>(s->config[C_DRONES]);
    double before[3 * N_MAX_BODIES];
    std::memcpy(before, positions, 3 * n_drones * sizeof(double));
    for (int j = 0; j < n_drones; ++j) {
        b3SharedMemoryStatusHandle status = submit(
            client, b3RequestActualStateCommandInit(client, static_cast<int>(s->ids[j])));
        int body, nq, nu;
        const double *frame, *q, *qdot, *forces;
        if (status == nullptr ||
            !b3GetStatusActualState(status, &body, &nq, &nu, &frame, &q, &qdot, &forces)) {
            continue;  // (no status: a disconnected client; the last reading stays)
        }
        std::memcpy(positions + 3 * j, q, 3 * sizeof(double));
        double* row = b[B_MEASUREMENTS] + N_MEASUREMENT * j;
        std::memcpy(row, q + 3, 4 * sizeof(double));
        std::memcpy(row + 4, qdot, 6 * sizeof(double));
    }
    struct b3ContactInformation info;
    info.m_numContactPoints = 0;
    if (!drones_clear(*s, before, positions)) {
        s->config[C_CONTACT_QUERIES] += 1;
        submit(client, b3InitRequestContactPointInformation(client));
        b3GetContactPointInformation(client, &info);
    }
    for (int i = 0; i < info.m_numContactPoints; ++i) {
        if (s->n_contacts == N_MAX_CONTACTS) {
            s->n_dropped += info.m_numContactPoints - i;
            break;
        }
        const struct b3ContactPointData& point = info.m_contactPointData[i];
        int n = s->n_contacts++;
        int64_t* row = s->contacts + 3 * n;
        row[0] = s->substep;
        row[1] = point.m_bodyUniqueIdA;
        row[2] = point.m_bodyUniqueIdB;
        double* on = b[B_CONTACT_POSITIONS] + 6 * n;
        std::memcpy(on, point.m_positionOnAInWS, 3 * sizeof(double));
        std::memcpy(on + 3, point.m_positionOnBInWS, 3 * sizeof(double));
    }
    s->substep += 1;
    return 0;
}

}  // extern "C"
