// A plan's steps run on this machine (`table` and `cv` without --step): each step on its own
// thread once the steps it reads are done, its models taking turns of the machine's cores
// (learn::CoreShare), so a core that one step leaves idle — a pair whose source trains faster than
// its target — goes to the next step instead of waiting for the pair's end. Nothing trained depends
// on the order: each model trains on one thread.
//
// A step starts only when a core would otherwise idle and the step started last has said how many
// models it trains (CoreShare::Expect, or its first Take), so at most one step more than there are
// cores is under way. The steps the plan found done start first, in plan order (their jobs only
// check the cache: one of another recipe is refused before any training). Then steps start, and
// cores go to waiting models, by the longest chain of steps left that each heads (ChainCosts, from
// the plan's cost estimates; ties in plan order): a long chain's head first (the squares'
// grounding model before the M9 pairs that read it), then the long steps, which leaves the short
// ones to fill the cores at the end.
// The first job to throw stops the rest: `cancel` is raised (jobs that read it stop at their next
// report), no step starts after it, models waiting for a core get an exception, and the first error
// is rethrown once every thread has ended.
#pragma once

#include <atomic>
#include <functional>
#include <vector>

#include "blocks/learn/core_share.h"
#include "experiments/work_plan.h"

namespace blocks::tools {

// jobs[i] runs plan.steps[i] with its share of the cores: a job that trains on one thread (a
// grounding model) holds a turn itself (learn::CoreTurn); a pair's trainer takes one per model. An
// empty job is a step not run here (another process's, under --step), done as far as this run goes.
// Throws std::invalid_argument for cores < 1 or a jobs list of another length than the plan's.
void RunPlanSteps(const WorkPlan& plan, const std::vector<std::function<void(learn::CoreShare*)>>& jobs, int cores,
                  std::atomic<bool>* cancel);

}  // namespace blocks::tools
