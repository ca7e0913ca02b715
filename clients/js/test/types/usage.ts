// Compiled (never run) by the js_client_types test: the declarations in src/hatp.d.ts must
// describe the README's example, and reject wrong uses (@ts-expect-error lines).
import { HatpClient, HatpError, type HatpEvent, type PlanJob, type PlanResult } from '../../src/hatp.js';

export async function example(url: string): Promise<number | null> {
  const c = new HatpClient(url, { token: 'x', timeoutMs: 1000 });
  const dwr = await c.findSession('dwr');
  const { id } = await c.createSession(dwr.domain, { name: 'demo', state: '' });
  const events = c.events(id, { lastEventId: 3, onStatus: (s) => void s });
  await events.connected;
  const job: PlanJob = await c.requestPlan(id, 'Transport(C1,P21)', { mode: 'first', replan: true });
  const done = await c.waitPlan(job.id, 5000);
  const r: PlanResult | undefined = done.result;
  const lanes: string[] = Object.keys(r?.streams ?? {});
  const firstStart: number | undefined = r?.schedule?.[0]?.start;
  const why: string | undefined = r?.explanation?.message;
  const where: string | undefined = r?.explanation?.location;
  void lanes;
  void firstStart;
  void why;
  void where;
  await c.postUpdate(id, { changes: [{ entity: 'R1', attribute: 'at', value: 'L2' }], seq: 2 });
  const e: HatpEvent | null = await events.next(100);
  for await (const ev of events) {
    if (ev.type === 'replanned') break;
  }
  try {
    await c.getPlan('p1', 100);
  } catch (err) {
    if (err instanceof HatpError) return err.status + (err.retryAfter ?? 0);
  }
  // @ts-expect-error the mode is 'optimal' or 'first'
  await c.requestPlan(id, 'g', { mode: 'fastest' });
  // @ts-expect-error an explanation's kind is one of six
  const kind: NonNullable<PlanResult['explanation']>['kind'] = 'precondition';
  void kind;
  // @ts-expect-error a change names its entity
  await c.postUpdate(id, { changes: [{ attribute: 'at', value: 'L2' }] });
  return e?.id ?? null;
}
