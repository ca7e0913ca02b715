#include "session.hpp"

#include "hatp/diagnostics.hpp"

namespace hatp::server {

std::optional<Service::Session::Run> Service::Session::run(const std::string& plan,
                                                           size_t action) const {
  auto p = runs.find(plan);
  if (p == runs.end()) return std::nullopt;
  auto a = p->second.find(action);
  return a == p->second.end() ? std::nullopt : std::optional<Run>(a->second);
}

void Service::Session::setRun(const std::string& plan, size_t action, std::optional<Run> r) {
  runUndo_.emplace_back(plan, action, run(plan, action));
  putRun(plan, action, r);
}

void Service::Session::putRun(const std::string& plan, size_t action, std::optional<Run> r) {
  if (r)
    runs[plan][action] = *r;
  else if (auto p = runs.find(plan); p != runs.end())
    p->second.erase(action);
  if (r == Run::Started)
    running.insert({plan, action});
  else
    running.erase({plan, action});
}

void Service::Session::setSourceSeq(const std::string& source, int64_t seq) {
  auto it = sourceSeqs.find(source);
  sourceUndo_.emplace_back(
      source, it == sourceSeqs.end() ? std::nullopt : std::optional<int64_t>(it->second));
  sourceSeqs[source] = seq;
}

const beliefs::BeliefModel* Service::Session::observed() {
  if (!observabilityCompiled_) {
    observabilityCompiled_ = true;
    try {
      observability_ = beliefs::compileBeliefModel(*model);
      if (!observability_->declared) observability_.reset();
    } catch (const DiagnosticError&) {
    }
  }
  return observability_.get();
}

Service::Session::Savepoint::Savepoint(Session& s)
    : s_(s),
      worldMark_(s.world->mark()),
      geometryMark_(s.geometry ? s.geometry->mark() : 0),
      runUndoMark_(s.runUndo_.size()),
      sourceUndoMark_(s.sourceUndo_.size()),
      done_(s.done),
      invalid_(s.invalid),
      replanPending_(s.replanPending),
      lastSeq_(s.lastSeq),
      updatesApplied_(s.updatesApplied),
      replansLeft_(s.replansLeft) {
  beliefMarks_.reserve(s.beliefs.size());
  for (auto& [agent, belief] : s.beliefs) beliefMarks_.push_back(belief->mark());
}

Service::Session::Savepoint::~Savepoint() {
  if (open_) rollback();
}

void Service::Session::Savepoint::keep() {
  open_ = false;
}

void Service::Session::Savepoint::commit() {
  open_ = false;
  s_.world->commit();
  for (auto& [agent, belief] : s_.beliefs) belief->commit();
  s_.runUndo_.clear();
  s_.sourceUndo_.clear();
  // Occupancy updates are applied once journaled (the octree has no cheap undo).
  if (s_.geometry) s_.geometry->commit();
}

void Service::Session::Savepoint::rollback() {
  open_ = false;
  s_.world->undoTo(worldMark_);
  if (s_.geometry) s_.geometry->rollback(geometryMark_);
  size_t k = 0;
  for (auto& [agent, belief] : s_.beliefs) belief->undoTo(beliefMarks_[k++]);
  for (size_t i = s_.runUndo_.size(); i > runUndoMark_; --i) {
    auto& [plan, action, before] = s_.runUndo_[i - 1];
    s_.putRun(plan, action, before);
  }
  s_.runUndo_.resize(runUndoMark_);
  for (size_t i = s_.sourceUndo_.size(); i > sourceUndoMark_; --i) {
    auto& [source, before] = s_.sourceUndo_[i - 1];
    if (before)
      s_.sourceSeqs[source] = *before;
    else
      s_.sourceSeqs.erase(source);
  }
  s_.sourceUndo_.resize(sourceUndoMark_);
  s_.done = std::move(done_);
  s_.invalid = invalid_;
  s_.replanPending = replanPending_;
  s_.lastSeq = lastSeq_;
  s_.updatesApplied = updatesApplied_;
  s_.replansLeft = replansLeft_;
}

}  // namespace hatp::server
