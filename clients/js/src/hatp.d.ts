// Type declarations of the hatpd client (hatp.js). Shapes follow docs/api.md.

export type Json = null | boolean | number | string | Json[] | { [key: string]: Json };

export declare const FINISHED_STATUSES: readonly ['succeeded', 'failed', 'cancelled'];

export interface ErrorObject {
  code: string;
  message: string;
  details: Record<string, Json>;
}

export declare class HatpError extends Error {
  constructor(status: number, code: string, message: string, details?: Record<string, Json>, headers?: Record<string, string>);
  readonly status: number;
  readonly code: string;
  /** The server's message (`message` is "status code: message"). */
  readonly serverMessage: string;
  readonly details: Record<string, any>;
  readonly headers: Record<string, string>;
  /** Seconds from Retry-After (429, 503), or null. */
  readonly retryAfter: number | null;
}

export declare class TransportError extends Error {
  constructor(message: string, cause?: unknown);
}

export interface Diagnostic {
  file: string;
  line: number;
  column: number;
  severity: string;
  message: string;
  text: string;
}

export interface DomainSummary {
  actions: string[];
  entities: number;
  tasks: string[];
  types: string[];
  warnings: Diagnostic[];
}

export interface DomainInfo {
  id: string;
  name: string;
  source?: string;
  summary?: DomainSummary;
}

export interface SessionRef {
  id: string;
  name: string;
  domain: string;
}

export interface CurrentPlan {
  id: string;
  version: number;
  goal: string;
  actions: number;
  actions_done: number;
  invalid: boolean;
}

export type Entity = Record<string, Json> & { '@type': string };

export interface SessionInfo {
  id: string;
  name: string;
  domain: string;
  seq: number;
  current_plan: CurrentPlan | null;
  world: Record<string, Entity>;
}

export interface CreatedSession {
  id: string;
  name: string;
  domain: string;
  entities: number;
}

export interface Change {
  entity: string;
  attribute: string;
  value?: Json;
  add?: Json;
  remove?: Json;
  observed_by?: string[];
}

export interface Observation {
  agent: string;
  entity: string;
  attribute: string;
  value?: Json;
  add?: Json;
  remove?: Json;
}

export interface ActionStatus {
  plan: string;
  action: number;
  status: 'started' | 'succeeded' | 'failed';
  reason?: string;
  apply_effects?: boolean;
}

/** A sensor update of a session's occupancy map (docs/api.md): `points` is base64 of
 * little-endian float32 x, y, z per point. */
export type OccupancyItem =
  | { type: 'cloud'; origin: [number, number, number]; points: string; max_range?: number }
  | { type: 'occupied' | 'free' | 'clear'; min: [number, number, number]; max: [number, number, number] };

export interface Occupancy {
  resolution: number;
  version: number;
  occupied: number;
  points_inserted: number;
  pending_changes: number;
  /** The octree's occupied leaves: centre x, y, z and size (m). */
  voxels: [number, number, number, number][];
  /** With `keys`: the occupied set at the finest resolution, as OctoMap keys. */
  keys?: [number, number, number][];
}

export interface UpdateRequest {
  changes?: Change[];
  observations?: Observation[];
  scene?: Json[];
  occupancy?: OccupancyItem[];
  action_status?: ActionStatus;
  seq?: number;
  source?: string;
}

export interface UpdateResult {
  applied: boolean;
  seq: number;
  changes?: number;
  action_status?: Record<string, Json> | null;
  last_seq?: number;
  reason?: string;
}

export interface PlanOptions {
  mode?: 'optimal' | 'first';
  time_limit_ms?: number;
  node_limit?: number;
  depth_limit?: number;
  replan?: boolean;
  social_rules?: Json;
  belief_aware?: Json;
  geometric?: Json;
  [option: string]: unknown;
}

export interface PlanAction {
  id: number;
  name: string;
  args: string[];
  /** The actor first. */
  agents: string[];
  cost: number;
  duration: number;
  /** Belief-aware plans: an inform action that corrects an agent's belief. */
  belief_sync?: boolean;
  /** ...added by the search where a false belief blocked an action. */
  inserted?: boolean;
  [extra: string]: unknown;
}

export interface TreeNode {
  id: number;
  task: string;
  args: string[];
  parent?: number;
  /** Task nodes. */
  method?: string;
  method_index?: number;
  decomposition?: number;
  bindings?: Record<string, string>;
  children?: number[];
  /** Leaves: index into `actions`. */
  action?: number;
}

export interface CausalLink {
  from: number;
  to: number;
  attribute: string;
  kind: 'producer-consumer' | 'interference';
  cross_stream: boolean;
  synchronises: boolean;
}

export interface ScheduledAction {
  id: number;
  action: string;
  start: number;
  end: number;
}

export interface AgentMetrics {
  busy: number;
  idle: number;
  waiting_on_others: number;
  start: number;
  end: number;
  effort: number;
}

/** Where a search without a plan failed deepest (schemas/plan_result.schema.json). */
export interface FailureExplanation {
  kind: 'method_precondition' | 'binding' | 'action_precondition' | 'blocked' | 'social_rule' | 'cost_bound';
  message: string;
  depth: { actions: number; tree_nodes: number };
  within: string[];
  task?: string;
  method?: string;
  decomposition?: number;
  decomposition_name?: string;
  action?: string;
  condition?: string;
  location?: string;
  also_failed?: { method: string; decomposition: number; condition: string; location: string }[];
  rule?: string;
  agent?: string;
  fact?: string;
  believed?: string;
  actual?: string;
  bindings?: Record<string, string>;
}

export interface PlanResult {
  status: 'optimal' | 'first' | 'best_before_limit' | 'no_plan' | 'limit_no_plan' | 'cancelled' | 'error';
  cost: number | null;
  action_cost?: number;
  penalty?: number;
  goal: string;
  actions: PlanAction[];
  tree: { roots: number[]; nodes: TreeNode[] };
  stats: Record<string, Json>;
  streams?: Record<string, number[]>;
  links?: CausalLink[];
  order?: [number, number][];
  schedule?: ScheduledAction[];
  makespan?: number;
  metrics?: Record<string, AgentMetrics>;
  social_rules?: SocialRulesReport;
  beliefs?: BeliefsReport;
  explanation?: FailureExplanation;
  error?: Json;
  [extra: string]: unknown;
}

export interface SocialRuleScore {
  value: number;
  bound: number;
  satisfied: boolean;
  violations: number;
  penalty: number;
  [detail: string]: unknown;
}

export interface SocialRuleReport {
  name: string;
  kind: string;
  hard: boolean;
  mode: 'hard' | 'soft';
  enabled: boolean;
  weight?: number;
  score: SocialRuleScore | null;
  satisfied: boolean | null;
  penalty: number | null;
  [extra: string]: unknown;
}

export interface SocialRulesReport {
  rules: SocialRuleReport[];
  humans: string[];
  penalty: number | null;
  [extra: string]: unknown;
}

export interface StepDivergence extends Divergence {
  known?: boolean;
  matters?: boolean;
  needed_by?: number | null;
  synced_by?: number | null;
}

export interface BeliefsReport {
  agents: string[];
  sync_actions: number[];
  blocked: { action: number; agent: string | null }[];
  /** steps[0]: before the first action; then after each action (`after`). */
  steps: { after: number | null; divergences: Record<string, StepDivergence[]> }[];
  [extra: string]: unknown;
}

export type JobStatus = 'queued' | 'running' | 'succeeded' | 'failed' | 'cancelled';

export interface PlanJob {
  id: string;
  session: string;
  version: number;
  status: JobStatus;
  goal?: string;
  options?: PlanOptions;
  created_ms?: number;
  replaces?: string;
  result?: PlanResult;
}

export interface StatelessPlanRequest {
  domain: string;
  goal: string;
  state?: string;
  functions?: Record<string, number | string>;
  options?: PlanOptions;
}

export interface Belief {
  agent: string;
  session: string;
  beliefs: Record<string, Entity>;
  divergences: Divergence[];
}

export interface Divergence {
  entity: string;
  attribute: string;
  belief: Json;
  world: Json;
}

export type EventType =
  | 'plan_queued' | 'progress' | 'plan_found' | 'plan_failed' | 'plan_cancelled' | 'update_applied'
  | 'plan_invalidated' | 'replanned' | 'replan_failed' | 'closed';

export interface HatpEvent {
  /** null only for `closed`. */
  id: number | null;
  type: EventType | string;
  data: any;
}

export declare class SseParser {
  push(text: string): HatpEvent[];
}

export interface ClientOptions {
  token?: string;
  timeoutMs?: number;
  fetch?: typeof fetch;
}

export interface EventStreamOptions {
  lastEventId?: number | null;
  reconnect?: boolean;
  retryMs?: number;
  idleTimeoutMs?: number;
  signal?: AbortSignal;
  /** Called when a connection is answered, before each reconnection, and at the end. */
  onStatus?: (status: 'connected' | 'reconnecting' | 'ended') => void;
}

export declare class EventStream implements AsyncIterable<HatpEvent> {
  readonly sessionId: string;
  /** Id of the last event received (sent as Last-Event-ID on reconnection). */
  lastEventId: number | null;
  /** How many times the stream was opened. */
  readonly connections: number;
  /** Resolves once the first connection is answered. */
  readonly connected: Promise<void>;
  /** The next event, or null once the stream has ended; rejects (TimeoutError) after timeoutMs. */
  next(timeoutMs?: number): Promise<HatpEvent | null>;
  waitFor(predicate: (e: HatpEvent) => boolean, timeoutMs?: number): Promise<HatpEvent>;
  /** Ends the current connection; the stream reconnects and resumes. */
  dropConnection(): void;
  close(): void;
  /** Leaving a for-await loop closes the stream. */
  [Symbol.asyncIterator](): AsyncIterator<HatpEvent>;
}

export declare class HatpClient {
  constructor(baseUrl?: string, options?: ClientOptions);
  readonly baseUrl: string;
  token: string | null;
  request(method: string, path: string, body?: Json, options?: { query?: Record<string, Json>; timeoutMs?: number }): Promise<any>;

  health(): Promise<{ status: string; queued_jobs: number; uptime_s: number }>;
  version(): Promise<{ api: string; name: string; version: string }>;

  createDomain(source: string, name?: string): Promise<DomainInfo & { summary: DomainSummary }>;
  listDomains(): Promise<DomainInfo[]>;
  getDomain(id: string): Promise<Required<DomainInfo>>;
  deleteDomain(id: string): Promise<{ deleted: string }>;

  createSession(domain: string, options?: {
    state?: string; name?: string; beliefs?: Record<string, Change[]>; agents?: string[]; scene?: Json;
  }): Promise<CreatedSession>;
  listSessions(): Promise<SessionRef[]>;
  findSession(name: string): Promise<SessionRef>;
  getSession(id: string): Promise<SessionInfo>;
  deleteSession(id: string): Promise<{ deleted: string }>;
  getBeliefs(id: string, agent: string): Promise<Belief>;
  getDivergences(id: string): Promise<Record<string, Divergence[]>>;
  postUpdate(id: string, update: UpdateRequest): Promise<UpdateResult>;
  getOccupancy(id: string, options?: { keys?: boolean }): Promise<Occupancy>;

  requestPlan(sessionId: string, goal: string, options?: PlanOptions): Promise<PlanJob>;
  getPlan(id: string, waitMs?: number): Promise<PlanJob>;
  waitPlan(id: string, timeoutMs?: number): Promise<PlanJob>;
  cancelPlan(id: string): Promise<{ id: string; status: 'cancelling' }>;
  plan(request: StatelessPlanRequest, options?: { timeoutMs?: number }): Promise<PlanResult>;

  events(sessionId: string, options?: EventStreamOptions): EventStream;
}
